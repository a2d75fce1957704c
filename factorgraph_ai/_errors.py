"""Exceptions raised by the toolkit.

Every error names the node, factor or input at fault and says how to fix it, so that a
user never has to read a numpy or GTSAM traceback to find out what went wrong.
"""


class ModelError(ValueError):
    """Base class of every error about a model, its data or its beliefs."""


class DuplicateNameError(ModelError):
    """A node or factor name is used twice in one graph."""


class UnknownNodeError(ModelError):
    """A name that is not a node of the graph (or a factor refers to no node)."""


class ForeignNodeError(ModelError):
    """A node of another graph was used in this graph's factor."""


class DimensionError(ModelError):
    """Shapes that do not fit: target against mean, a matrix against a node, data."""


class NoiseError(ModelError):
    """A variance, precision or covariance that is not symmetric positive definite."""


class DataError(ModelError):
    """Missing, extra or non-finite inputs or beliefs."""


class IndeterminateError(ModelError):
    """Latents that the factors do not determine (a singular Hessian)."""


class DivergenceError(ModelError):
    """Gradient descent left the finite numbers: the rate or dt is too large."""


class CovarianceTooLargeError(ModelError):
    """A full covariance that would need more memory than the stated limit."""


class BackendError(ModelError):
    """An operation the chosen compile backend does not offer (dense maps of a sparse graph)."""


class FolderBusyError(ModelError):
    """Another run holds the lock of the output folder (two runs writing one folder)."""


class ConvergenceError(ModelError):
    """An iterative solver stopped before converging (Gauss-Newton's steps stalled)."""


class OutputFolderError(ModelError):
    """An output folder that would be replaced holds files that are not a previous run's."""


class GtsamError(ModelError):
    """GTSAM itself failed on a graph that our checks passed; names the factors of the variable."""
