"""The simulated station and what both stations share: the scenario, the models, the
policy side; the hardware station and make_station are in drake_phri/hardware/."""
