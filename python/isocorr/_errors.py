"""The exceptions isocorr raises (the native module raises these classes)."""


class IsocorrError(Exception):
    """Any failure of isocorr. Raised as itself only for a bug in isocorr
    (the CLI's exit code 1): please report it."""


class BadInputError(IsocorrError, ValueError):
    """Bad input: arrays of the wrong shape or dtype, non-finite
    coordinates, a face index out of range, an empty or non-manifold mesh,
    an unreadable mesh file, bad ground truth, a bad manifest or shard
    folders, or options these meshes cannot meet (such as more bases than
    the mesh has vertices) (the CLI's exit codes 2 and 3). The message is the
    library's, naming the mesh and the vertex, face or entry."""


class ResourceLimitError(IsocorrError):
    """The run would need more memory for distance fields and base
    matrices than ``memory_limit_mib`` (the CLI's exit code 5)."""


class OutputError(IsocorrError, OSError):
    """An output (a folder, ``pairs/NAME.json``, ``summary.csv``) could not
    be created or written (the CLI's exit code 4). The message names the
    file."""
