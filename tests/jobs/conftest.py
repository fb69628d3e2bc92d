"""The pixel dataset fixtures of tests/data/test_embeddings.py, for the jobs that read it."""

from tests.data.test_embeddings import data_copy, pixel_dir  # noqa: F401 (fixtures)
