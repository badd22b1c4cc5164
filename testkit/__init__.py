"""The harness the tests and the benchmarks share: a robot peer speaking the real wire formats,
process and network helpers, API clients with the test accounts, and PostgreSQL schemas.

It is an installed package (not a folder under `tests/`) so that `bench/` scripts import it
without editing `sys.path`, and so that a lab can drive its own service with the same robot peer.
"""
