"""Devices: the shop floor's real vehicles, reached over VDA 5050 on MQTT (docs/devices.md).

A sibling of `lmas_kg.simulation`: both play the physical side for the holons, one on a
simulated clock, one through a broker to vehicles (or to the `lmas_fleet` simulator).
"""
