"""The two FDI layers of the paper as plain classes, knowing nothing of Gymnasium or PettingZoo.

Layer 1, continuous FDI (paper section 3):

* :mod:`~coopfdi_env.fdi.models`: the eight operating-mode models and ``BankParams``;
* :mod:`~coopfdi_env.fdi.bank`: ``KalmanBank``, the bank of Kalman filters and the probabilities;
* :mod:`~coopfdi_env.fdi.continuous`: ``ContinuousDetector``, decisions and the virtual-bumper probe;
* :mod:`~coopfdi_env.fdi.detectors`: the detector plugin interface (``Detector``) of the layer-1
  campaign, and the built-in detectors.

Layer 2, cooperative FDI (paper section 4):

* :mod:`~coopfdi_env.fdi.pairwise`: the pairwise tests and their statistics (eqs. 14-18);
* :mod:`~coopfdi_env.fdi.messages`: readings, messages and test reports;
* :mod:`~coopfdi_env.fdi.node`: one robot's side of a meeting (its readings, message and tests);
* :mod:`~coopfdi_env.fdi.ledger`: the coordination layer's statuses;
* :mod:`~coopfdi_env.fdi.cooperative`: ``CooperativeDiagnoser``, meetings and tests for a team.

The env wrappers (``coopfdi_env.wrappers``) are thin adapters over these classes.
"""

from .bank import BACKENDS, FilterpyKalmanBank, KalmanBank, NumpyKalmanBank
from .continuous import PROBE_MODES, PROBE_STATES, ContinuousDetector
from .cooperative import CooperativeDiagnoser, CoopParams
from .detectors import (
    BankDetector,
    BankPosteriorDetector,
    CusumDetector,
    CusumParams,
    Decision,
    Detector,
    make_detector,
    resolve_detector,
)
from .ledger import KINDS, SENSORS, STATUSES
from .messages import MeetingMessage, MeetingRecord, PeerSighting, Reading, TestReport, readings_from_arrays
from .models import HYPOTHESES, N_HYPOTHESES, BankParams, ModelSet, build_models, lambda_mu
from .pairwise import (
    angle_mean_deg,
    compass_difference,
    d_p,
    false_alarm_rate,
    pair_test,
    sample_count,
    sonar_difference,
    sonar_mean_m,
    threshold_for_samples,
    wrap180,
)

__all__ = [
    # layer 1
    "HYPOTHESES",
    "N_HYPOTHESES",
    "BankParams",
    "ModelSet",
    "build_models",
    "lambda_mu",
    "BACKENDS",
    "KalmanBank",
    "NumpyKalmanBank",
    "FilterpyKalmanBank",
    "PROBE_MODES",
    "PROBE_STATES",
    "ContinuousDetector",
    "Detector",
    "Decision",
    "BankDetector",
    "BankPosteriorDetector",
    "CusumDetector",
    "CusumParams",
    "make_detector",
    "resolve_detector",
    # layer 2
    "SENSORS",
    "STATUSES",
    "KINDS",
    "CoopParams",
    "CooperativeDiagnoser",
    "PeerSighting",
    "Reading",
    "readings_from_arrays",
    "MeetingMessage",
    "TestReport",
    "MeetingRecord",
    "d_p",
    "sample_count",
    "threshold_for_samples",
    "false_alarm_rate",
    "wrap180",
    "angle_mean_deg",
    "sonar_mean_m",
    "sonar_difference",
    "compass_difference",
    "pair_test",
]
