"""Reading the lab's torch checkpoint files safely (weights_only=True), with one clear error for a bad file."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from gtr2l.errors import UserError


def read_marked_checkpoint(path: str | Path, fmt: str, kind: str, fix: str) -> dict[str, Any]:
    """The dict saved at `path` whose "format" field is `fmt`; a missing, unreadable or foreign file -> UserError.

    `kind` names what the file should be ("an agent checkpoint"), `fix` says what to pass instead.
    """
    import torch

    path = Path(path)
    if not path.is_file():
        raise UserError(f"{path} does not exist; {fix}")
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many types for a corrupt, truncated or pickled foreign file
        raise UserError(f"{path} is not a readable torch checkpoint ({type(exc).__name__}); {fix}") from None
    if not isinstance(data, dict) or data.get("format") != fmt:
        raise UserError(f"{path} is not {kind} (no '{fmt}' marker); {fix}")
    return data
