"""A fleet of simulated VDA 5050 2.1.0 vehicles, one per equipment unit of a case.

Written from the VDA 5050 specification alone, apart from the project's master control
(`lmas_kg`, which it never imports: an import-linter contract checks it), so tests that
drive it check our master side against an independent reading of the standard. It reads
the case's JSON files itself (the public input format, docs/inputs.md). docs/devices.md
describes what it does; `lmas fleet CASE --mqtt URL` (or `python -m lmas_fleet`) runs it.
"""
