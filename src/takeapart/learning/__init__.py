"""Learning from demonstration: demonstrations, GMM/TP-GMM (EM, K by BIC), GMR, region Q and
the model store.

Everything here is written on numpy/scipy: no library does TP-GMM well (see `tpgmm`). What a
planner calls:

    stored = ModelStore(root).get(robot, stage)           # the "TP-GMM server"
    gmm = stored.reproduce({"start": T_base_start, "goal": T_base_goal,
                            "obstacle": T_base_obstacle})  # eq. 7: adapted GMM [t, x, y, z]
    Q = RegionQ.from_gmm(gmm)                              # high-likelihood region in xyz
    Q.contains(p)  /  Q.sample(n, rng)  /  Q.reference_path(50)

Training: `train_tpgmm(demos, k_range, rng=rng) -> (TPGMM, BicTable)`.
"""

from takeapart.learning.demos import Demonstration, load_demonstrations, save_demonstrations
from takeapart.learning.gmm import GMM, BicTable, fit_gmm, select_k_by_bic
from takeapart.learning.gmr import ReferencePath, reference_path, regress
from takeapart.learning.region import RegionQ, chi2_bound
from takeapart.learning.store import ModelStore, StoredModel, load_model, save_model
from takeapart.learning.tpgmm import TPGMM, fit_tpgmm, frames_from_poses
from takeapart.learning.train import TrainingSummary, train_tpgmm

__all__ = [
    "GMM",
    "TPGMM",
    "BicTable",
    "Demonstration",
    "ModelStore",
    "ReferencePath",
    "RegionQ",
    "StoredModel",
    "TrainingSummary",
    "chi2_bound",
    "fit_gmm",
    "fit_tpgmm",
    "frames_from_poses",
    "load_demonstrations",
    "load_model",
    "reference_path",
    "regress",
    "save_demonstrations",
    "save_model",
    "select_k_by_bic",
    "train_tpgmm",
]
