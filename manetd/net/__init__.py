"""Networking: routing view from the kernel table, beacon codec and transports."""
