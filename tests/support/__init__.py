"""Test support shared by the tests and the benchmarks (not part of any distribution).

``harness``: a real Zenoh bus on loopback and real service subprocesses; ``dockerstack``: one
docker compose project of a test's own; ``grasp``: where a gripper holds an object. Importable as
``support`` because the pytest configuration puts ``tests/`` on ``sys.path`` (``pythonpath``);
a benchmark adds ``tests/`` itself.
"""
