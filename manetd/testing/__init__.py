"""Test support that production code never imports: the daemon harness (a whole
daemon against fake devices) and the route shapes babeld and olsrd write."""
