"""Many Crazyflies at once: the fleet file and what is done to every drone in it."""
