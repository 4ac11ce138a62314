"""Test tiers: ``make test`` runs everything but the ``slow`` tier (soaks, many random
missions) on all cores; ``make test-slow`` (and CI, after ``make test``) runs the slow tier.
A test with a fast and a slow variant is parametrised, the slow one marked."""

from hypothesis import settings

# make test and make test-slow (so CI): the same examples on every run and machine
# (reproducible failures and durations); make explore and a bare pytest draw new
# examples each run.
settings.register_profile("repeatable", derandomize=True)


def pytest_configure(config):
    config.addinivalue_line(
        "markers", "slow: the long tier (soaks, many random missions); make test-slow runs it"
    )

