"""VDA 5050 2.1.0 master control side: topics, messages, the floor map, schema checks."""
