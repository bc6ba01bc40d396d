"""Trial protocols (`trials/*.toml`): blocks of scenarios x seeds, practice before measured drives, the block order
counterbalanced by a Latin square row chosen by the participant's index, and the pseudonym rule.

Its own module, below both the runner (app/trials.py) and the report (app/trial_report.py), which read it.
Participants are pseudonyms: `check_pseudonym` refuses anything that looks like an e-mail address or a name
("First Last"), since recordings are shared with others.
"""

from __future__ import annotations

import re
import tomllib
from dataclasses import dataclass
from pathlib import Path

from gtr2l.errors import UserError

TRIALS_DIR = Path(__file__).resolve().parent.parent / "trials"
DEVICES = ("keyboard", "wheel", "can")
COUNTERBALANCE = ("latin-square", "fixed")
PRACTICE, MEASURED = "practice", "measured"
FINISHED = ("collision", "goal", "time limit")  # outcomes of a drive that ended (recordings index)
PRETRAINED = Path(__file__).resolve().parent.parent / "gtr2l" / "pretrained"

_PSEUDONYM = re.compile(r"[A-Za-z0-9][A-Za-z0-9_-]{1,31}")
_EMAIL = re.compile(r"[^@\s]+@[^@\s]+")
_NAME = re.compile(r"[A-Z][a-z]+(?:[ ._-]+[A-Z][a-z]+)+")  # "Jane Doe", "Jane.Doe", "Anne-Marie_Smith"
_NAME_FIX = "use a code such as P07 (letters, digits, - and _, no spaces)"


def check_pseudonym(text: str) -> str:
    """The pseudonym itself, or a UserError when it is empty, an e-mail address or looks like a real name."""
    if _EMAIL.search(text):
        raise UserError(
            f"participant {text!r} looks like an e-mail address; recordings must never name a person: {_NAME_FIX}"
        )
    if _NAME.fullmatch(text.strip()) or len(text.split()) > 1:
        raise UserError(
            f"participant {text!r} looks like a real name; recordings must never name a person: {_NAME_FIX}"
        )
    if not _PSEUDONYM.fullmatch(text):
        raise UserError(f"participant {text!r} is not a valid pseudonym; {_NAME_FIX}")
    return text


def participant_index(pseudonym: str, given: int | None) -> int:
    """--index if given, else the number in the pseudonym (P07 -> 7): it picks the Latin-square row."""
    if given is not None:
        if given < 0:
            raise UserError(f"--index must be 0 or more, got {given}")
        return given
    digits = re.findall(r"\d+", pseudonym)
    if not digits:
        raise UserError(
            f"participant {pseudonym!r} has no number to counterbalance by; pass --index N "
            "(0, 1, 2, ... in the order participants are enrolled) or use a pseudonym such as P07"
        )
    return int(digits[-1])


# -- protocols -------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Block:
    """One scenario's drives within a protocol."""

    name: str
    scenario: str
    flow: str
    seeds: tuple[int, ...]  # measured drives, in order
    practice_seeds: tuple[int, ...] = ()  # practice drives before them (not scored)
    show_overlay: bool = False  # risk overlay (gauge, f series, risk colouring, predicted path)
    show_shadow: bool = False  # the shadow agent's suggested action (inside the overlay's card)
    instructions: str = ""


@dataclass(frozen=True)
class Protocol:
    name: str  # also the folder its recordings go to
    title: str
    path: Path
    blocks: tuple[Block, ...]
    device: str = "keyboard"
    counterbalance: str = "latin-square"
    countdown: int = 3
    break_seconds: float = 0.0
    intro: str = ""


@dataclass(frozen=True)
class Drive:
    """One planned drive of one participant."""

    index: int  # position in the participant's whole sequence (0-based): the recording's trial_drive
    block: Block
    block_position: int  # which block this is in the participant's order (0-based)
    phase: str  # PRACTICE | MEASURED
    seed: int
    number: int  # 1-based within its block and phase
    of: int  # how many drives its block has of that phase


_TOP_KEYS = {"name", "title", "device", "counterbalance", "countdown", "break_seconds", "intro", "blocks"}
_BLOCK_KEYS = {"name", "scenario", "flow", "seeds", "practice_seeds", "show_overlay", "show_shadow", "instructions"}


def resolve_protocol_path(text: str | Path) -> Path:
    path = Path(text)
    if path.is_file():
        return path
    for cand in (TRIALS_DIR / path, TRIALS_DIR / f"{path}.toml"):
        if cand.is_file():
            return cand
    shipped = ", ".join(sorted(p.name for p in TRIALS_DIR.glob("*.toml")))
    raise UserError(f"protocol {text} not found; pass a protocol TOML file (shipped in trials/: {shipped})")


def load_protocol(text: str | Path) -> Protocol:
    """Read and check a protocol file; every mistake is a UserError naming the key and the fix."""
    from gtr2l.scenarios.registry import check_flow, get_spec

    path = resolve_protocol_path(text)
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as err:
        raise UserError(f"protocol {path} is not valid TOML ({err}); fix the line it names") from None

    def bad(msg: str) -> UserError:
        return UserError(f"protocol {path}: {msg}")

    if unknown := sorted(set(data) - _TOP_KEYS):
        raise bad(f"unknown key(s) {', '.join(unknown)}; valid: {', '.join(sorted(_TOP_KEYS))}")
    name = str(data.get("name", path.stem))
    if not _PSEUDONYM.fullmatch(name):
        raise bad(f"name {name!r} must be letters, digits, - and _ (it names the recordings folder)")
    device = data.get("device", "keyboard")
    if device not in DEVICES:
        raise bad(f"device {device!r} is not one of {', '.join(DEVICES)}")
    counterbalance = data.get("counterbalance", "latin-square")
    if counterbalance not in COUNTERBALANCE:
        raise bad(f"counterbalance {counterbalance!r} is not one of {', '.join(COUNTERBALANCE)}")
    raw_blocks = data.get("blocks") or []
    if not isinstance(raw_blocks, list) or not raw_blocks:
        raise bad("no [[blocks]]; add at least one block with a scenario and seeds")
    blocks = []
    for i, b in enumerate(raw_blocks, start=1):
        if unknown := sorted(set(b) - _BLOCK_KEYS):
            raise bad(f"block {i}: unknown key(s) {', '.join(unknown)}; valid: {', '.join(sorted(_BLOCK_KEYS))}")
        if "scenario" not in b:
            raise bad(f"block {i} has no scenario")
        try:
            spec = get_spec(str(b["scenario"]))
            flow = check_flow(spec, b.get("flow"))
        except UserError as err:
            raise bad(f"block {i}: {err}") from None
        seeds, practice = b.get("seeds") or [], b.get("practice_seeds") or []
        if not seeds or not all(isinstance(s, int) and s >= 0 for s in [*seeds, *practice]):
            raise bad(f"block {i}: seeds must be a non-empty list of non-negative integers (practice_seeds too)")
        if len(set(seeds)) != len(seeds) or set(seeds) & set(practice):
            raise bad(f"block {i}: a seed is repeated or is both a practice and a measured seed; make them distinct")
        blocks.append(
            Block(
                name=str(b.get("name", spec.name)),
                scenario=spec.name,
                flow=str(flow),
                seeds=tuple(seeds),
                practice_seeds=tuple(practice),
                show_overlay=bool(b.get("show_overlay", False)),
                show_shadow=bool(b.get("show_shadow", False)),
                instructions=str(b.get("instructions", "")).strip(),
            )
        )
    return Protocol(
        name=name,
        title=str(data.get("title", name)),
        path=path.resolve(),
        blocks=tuple(blocks),
        device=device,
        counterbalance=counterbalance,
        countdown=int(data.get("countdown", 3)),
        break_seconds=float(data.get("break_seconds", 0.0)),
        intro=str(data.get("intro", "")).strip(),
    )


def latin_square(n: int) -> list[list[int]]:
    """Rows of block orders: a Williams design for even n (each block in each position once and each block
    followed by each other once, balancing first-order carry-over), a cyclic Latin square for odd n."""
    if n % 2:
        return [[(k + r) % n for k in range(n)] for r in range(n)]
    first, lo, hi = [0], 1, n - 1
    for k in range(1, n):
        if k % 2:
            first.append(lo)
            lo += 1
        else:
            first.append(hi)
            hi -= 1
    return [[(k + r) % n for k in first] for r in range(n)]


def plan(protocol: Protocol, index: int) -> list[Drive]:
    """The participant's drives in order: per block (in the counterbalanced order) its practice, then its measured."""
    n = len(protocol.blocks)
    order = latin_square(n)[index % n] if protocol.counterbalance == "latin-square" else list(range(n))
    drives: list[Drive] = []
    for position, b in enumerate(order):
        block = protocol.blocks[b]
        for phase, seeds in ((PRACTICE, block.practice_seeds), (MEASURED, block.seeds)):
            for k, seed in enumerate(seeds):
                drives.append(Drive(len(drives), block, position, phase, seed, k + 1, len(seeds)))
    return drives
