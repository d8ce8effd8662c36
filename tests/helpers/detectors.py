"""A detector plugin of a user's own, for the plugin-interface tests (loaded as ``helpers.detectors:NeverAlarms``)."""

from coopfdi_env.fdi.detectors import Decision


class NeverAlarms:
    """The smallest detector a user can write: it never detects anything."""

    name = "never"
    hypotheses = None
    latches = False

    def __init__(self, *, robot, dt_s, noise, n_robots=1):
        self.n = n_robots

    def reset(self):
        pass

    def update(self, y, u):
        return Decision([False] * self.n, [None] * self.n)
