"""Building a scenario's SUMO net from its plain-XML sources with the wheel's `netconvert`, cached.

Sources live in ``gtr2l/scenarios/sumo/nets/<name>/`` (``.nod.xml``, ``.edg.xml`` and, where needed,
``.con.xml`` / ``.tll.xml``). The built net goes to ``<cache>/nets/<name>-<hash>/<name>.net.xml``, where the
hash covers the sources, the netconvert options and the SUMO version, so editing a source (or upgrading SUMO)
builds a fresh net and an unchanged one is reused. Builds write to a temporary folder first and are renamed
into place, so parallel processes never see half a net.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

from gtr2l.scenarios.sumo.binaries import sumo_binary

NETS_DIR = Path(__file__).resolve().parent / "nets"
SOURCE_KINDS = {
    ".nod.xml": "--node-files",
    ".edg.xml": "--edge-files",
    ".con.xml": "--connection-files",
    ".tll.xml": "--tllogic-files",
    ".typ.xml": "--type-files",
}
# Options every scenario net is built with: our coordinates kept as written, no U-turns.
BASE_OPTIONS = (
    "--offset.disable-normalization",
    "true",
    "--no-turnarounds",
    "true",
    "--junctions.corner-detail",
    "5",
    "--default.lanewidth",
    "3.2",
    "--no-warnings",
    "true",
)


class NetBuildError(RuntimeError):
    """netconvert rejected a scenario's sources (a bug in the repo's net files, not user input)."""


def cache_root() -> Path:
    """Where built nets and generated files go: $GTR2L_CACHE_DIR, else the repo's .cache/ (else ~/.cache/gtr2l)."""
    if os.environ.get("GTR2L_CACHE_DIR"):
        return Path(os.environ["GTR2L_CACHE_DIR"])
    repo = Path(__file__).resolve().parents[3]
    if os.access(repo, os.W_OK):
        return repo / ".cache"
    return Path.home() / ".cache" / "gtr2l"


def source_files(name: str, nets_dir: Path = NETS_DIR) -> list[Path]:
    folder = nets_dir / name
    files = sorted(p for p in folder.glob("*.xml") if any(p.name.endswith(k) for k in SOURCE_KINDS))
    if not files:
        raise NetBuildError(f"no net sources for scenario {name!r} in {folder}")
    return files


def sources_hash(files: list[Path], options: tuple[str, ...]) -> str:
    h = hashlib.sha256()
    h.update(_sumo_version().encode())
    for arg in BASE_OPTIONS + tuple(options):
        h.update(arg.encode() + b"\0")
    for f in files:
        h.update(f.name.encode() + b"\0" + f.read_bytes() + b"\0")
    return h.hexdigest()[:12]


def build_net(
    name: str,
    options: tuple[str, ...] = (),
    nets_dir: Path = NETS_DIR,
    cache: Path | None = None,
    junction_type: str | None = None,
) -> Path:
    """The path of scenario `name`'s built net, running netconvert first if its sources changed.
    `junction_type` (e.g. "unregulated", for the paper's collision model) replaces the type of every node that is
    neither a dead end nor signalised (the paper's signals stay signals)."""
    files = source_files(name, nets_dir)
    variant = () if junction_type is None else ("junction-type", junction_type)
    out_dir = (cache or cache_root()) / "nets" / f"{name}-{sources_hash(files, tuple(options) + variant)}"
    net = out_dir / f"{name}.net.xml"
    if net.is_file():
        return net
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{name}-", dir=out_dir.parent))
    try:
        cmd = [str(sumo_binary("netconvert"))]
        if junction_type is not None:
            files = [_retyped_nodes(f, junction_type, tmp) if f.name.endswith(".nod.xml") else f for f in files]
        for f in files:
            cmd += [next(opt for kind, opt in SOURCE_KINDS.items() if f.name.endswith(kind)), str(f)]
        cmd += [*BASE_OPTIONS, *options, "--output-file", str(tmp / net.name)]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0 or not (tmp / net.name).is_file():
            raise NetBuildError(f"netconvert failed for {name!r}:\n{proc.stderr.strip() or proc.stdout.strip()}")
        try:
            os.replace(tmp, out_dir)
        except OSError:  # another process finished the same build first
            if not net.is_file():
                raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return net


def _retyped_nodes(nodes: Path, junction_type: str, folder: Path) -> Path:
    """A copy of a node file in `folder` whose junctions (all but dead ends and signals) have type `junction_type`.
    Signals are kept: the paper's Scenarios 3-4 are about obeying them, and netconvert rejects a signal program on
    an unregulated node."""
    import xml.etree.ElementTree as ET

    tree = ET.parse(nodes)
    for node in tree.getroot().iter("node"):
        if node.get("type") not in ("dead_end", "traffic_light"):
            node.set("type", junction_type)
    out = folder / "sources" / nodes.name
    out.parent.mkdir(parents=True, exist_ok=True)
    tree.write(out)
    return out


def _sumo_version() -> str:
    from importlib import metadata

    try:
        return metadata.version("eclipse-sumo")
    except metadata.PackageNotFoundError:
        return ""
