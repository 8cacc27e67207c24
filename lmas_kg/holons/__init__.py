"""The execution holons as thin reactive rules over the knowledge graph (thesis 5.2).

Every holon is an individual of the execution graph, typed by a HOLLONTO class, linked by
`hol:controls` to what it controls and holding its current `hol:hasState`. A rule's
condition and effect are SPARQL files under `queries/holons/`; the Python modules here
only wire events (clock, neighbours' state changes, operator commands) to those rules.
"""
