"""The suite's shared settings: property tests (hypothesis) are seeded, so a run is reproducible and CI
never fails on an example that the previous run did not draw. A test's own ``@settings`` still sets its
example count; ``HYPOTHESIS_PROFILE=explore`` draws fresh examples (to look for new failures locally)."""

from __future__ import annotations

import os

from hypothesis import HealthCheck, settings

settings.register_profile("seeded", derandomize=True, database=None, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("explore", deadline=None, suppress_health_check=[HealthCheck.too_slow])
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "seeded"))
