<?xml version="1.0"?>
<!-- Lets `package://drake_phri/...` resolve to this folder with no network. -->
<package format="2">
  <name>drake_phri</name>
  <version>0.1.0</version>
  <description>Models of the drake_phri station: a PR2-like left arm with a wrist
    force/torque sensor, its base, a plank with a ball rolling on it, and the scene
    directives that place them.</description>
  <maintainer email="drake_phri@example.org">drake_phri</maintainer>
  <license>BSD-3-Clause</license>
</package>
