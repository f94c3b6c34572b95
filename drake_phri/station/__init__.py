"""The swappable hardware boundary: make_station(scenario) builds sim or hardware."""
