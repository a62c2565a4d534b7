"""The dynamics models: every kind behind the planners' one interface (`Predictor`).

- `poly2`, `poly3` (poly.py): `PolynomialDynamics` of degree 2 (the paper's) or 3;
- `gp` (gp.py): one Gaussian process per output (scikit-learn);
- `mlp` (mlp.py): scikit-learn's `MLPRegressor`;
- `ensemble` (ensemble.py): a bootstrap ensemble of 5 members of one of those (default poly2);
- combine.py: the stiffness blend of two models (paper eq. 4.1) and the clip of a zoo model in MPC;
- io.py: the one JSON file format of every kind; zoo.py: names, and loading any file;
- kernel.py: the compiled evaluation of the polynomials and their blends and ensembles;
- initial.py: the model an episode starts from, shared by `dough roll` and `dough compare` (it reads
  training data and stiffness estimates, so it is imported by name, not from here).

Every model learns the change of state, as the paper's does, and `predict` returns the next state.
scikit-learn only fits: each kind predicts with its own evaluation of its saved numbers, tested
equal to scikit-learn's predict (tests/test_dynamics.py, tests/test_models.py).
"""

from .base import DynamicsModel, Predictor
from .combine import BlendedDynamics, BoundedPredictor, beta_from_stiffness
from .ensemble import BootstrapEnsemble
from .gp import GaussianProcessDynamics
from .io import INPUT_NAMES, OUTPUT_NAMES
from .mlp import MLPDynamics
from .poly import PolynomialDynamics
from .zoo import MODEL_KINDS, load_model, load_model_with_record, make_model, model_name

__all__ = [
    "INPUT_NAMES",
    "MODEL_KINDS",
    "OUTPUT_NAMES",
    "BlendedDynamics",
    "BootstrapEnsemble",
    "BoundedPredictor",
    "DynamicsModel",
    "GaussianProcessDynamics",
    "MLPDynamics",
    "PolynomialDynamics",
    "Predictor",
    "beta_from_stiffness",
    "load_model",
    "load_model_with_record",
    "make_model",
    "model_name",
]
