"""Benchmarks run by ``eventkit bench``: each module has ``run(...) -> list[dict]`` of rows."""
