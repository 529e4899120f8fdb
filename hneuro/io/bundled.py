"""Files that ship with hneuro — the leg template and what a user starts from: example subjects,
scenarios, campaign specs, walking sessions and calibration protocols — found by name, and the
URDFs of the example-robot-data wheel.

The files live in two data packages mapped in pyproject.toml, which names each file:
``hneuro.urdf`` (the checkout's ``urdf/``: ``leg.urdf``; ``subjects/``: ``example``, ``small``,
``fatigue_prone``) and ``hneuro.campaigns`` (``campaigns/``: the campaign specs ``default``,
``mismatch``, ``subjects``; ``scenarios/``: ``paper`` — the paper's Section V written out, the
same as no scenario file — ``uncertain_person`` and ``walking``; ``sessions/``: ``fatigue`` and
``obstacles``; ``protocols/``: the calibration protocol ``default``). They are found with
importlib.resources, which gives the checkout's folder in an editable install and the copy in
site-packages in a plain wheel install — never a path beside the source tree. The research
campaigns, their scenarios and notes are the checkout's ``experiments/``, which is not package
data: run one by its path (``hneuro campaign experiments/forms/spec.toml``).

Wherever hneuro takes a subject, scenario, campaign, session or calibration protocol file it also
takes the name of a bundled one (the file stem): :func:`resolve_subject`, :func:`resolve_scenario`,
:func:`resolve_campaign`, :func:`resolve_session`, :func:`resolve_protocol`. An existing file
always wins over a bundled name.
"""

from __future__ import annotations

import importlib.metadata
import importlib.resources
import re
import textwrap
import tomllib
from dataclasses import dataclass
from pathlib import Path

from hneuro.io.errors import ConfigError


def _package_dir(package: str) -> Path:
    """The folder of one of hneuro's data packages, on disk."""
    try:
        root = importlib.resources.files(package)
    except ModuleNotFoundError:
        # An editable install made before the data packages existed maps only the code packages.
        raise RuntimeError(f"the data package {package} is not installed; reinstall hneuro "
                           "(in a checkout: pip install -e .)") from None
    if not isinstance(root, Path):
        # Subjects name their URDF by a path relative to the subject file, and Pinocchio reads
        # files by name, so a zipped install (a zipfile.Path here) cannot work.
        raise RuntimeError(f"hneuro must be installed as files on disk; {package} is {root!r}")
    return root


URDF_DIR = _package_dir("hneuro.urdf")
TEMPLATE_URDF = URDF_DIR / "leg.urdf"
SUBJECTS_DIR = URDF_DIR / "subjects"
DEFAULT_SUBJECT = SUBJECTS_DIR / "example.toml"
CAMPAIGNS_DIR = _package_dir("hneuro.campaigns")

# Where each kind of bundled file lives (None: none ships). Every scenario key defaults to the
# paper's Section V, so giving no scenario file is the example (``paper`` writes it out); the
# bundled scenarios are in campaigns/scenarios/, hneuro walk's sessions in campaigns/sessions/.
_FOLDERS: dict[str, Path | None] = {
    "subject": SUBJECTS_DIR,
    "scenario": CAMPAIGNS_DIR / "scenarios",
    "campaign": CAMPAIGNS_DIR,
    "session": CAMPAIGNS_DIR / "sessions",
    # calibration protocols (hneuro.io.protocol); the kind is the schema's name, as for the rest
    "calibration": CAMPAIGNS_DIR / "protocols",
}
KINDS: tuple[str, ...] = tuple(_FOLDERS)
_NOUNS = {"calibration": "calibration protocol"}  # how a message names a kind, where not its name

_DESCRIPTION_CHARS = 90  # one terminal line beside the name and path


@dataclass(frozen=True)
class Bundled:
    """One bundled file: ``kind`` (subject, scenario, campaign, session, calibration), ``name``
    (the file stem, what a user types), ``path`` and a one-line ``description``."""

    kind: str
    name: str
    path: Path
    description: str


def bundled_names(kind: str) -> tuple[str, ...]:
    """The names of the bundled files of ``kind`` (subject, scenario, campaign, session,
    calibration), sorted."""
    folder = _FOLDERS[kind]
    return tuple(sorted(p.stem for p in folder.glob("*.toml"))) if folder else ()


def _is_name(text: str) -> bool:
    # A bare stem, never something that looks like a path ("x.toml", "dir/x"), so a user's own
    # missing file is reported as missing instead of silently replaced by a bundled one.
    return re.fullmatch(r"[A-Za-z0-9_][A-Za-z0-9_-]*", text) is not None


def _not_found(kind: str, path: Path) -> ConfigError:
    names = bundled_names(kind)
    noun = _NOUNS.get(kind, kind)
    choices = (f"the bundled {noun}s are {', '.join(names)}" if names
               else f"no {noun} file is bundled")
    return ConfigError(path, None, f"file not found, and not the name of a bundled {noun} "
                                   f"({choices}; hneuro examples lists them)")


def resolve(kind: str, name_or_path: str | Path, base: Path | None = None) -> Path:
    """The file meant by a path or a bundled name.

    ``name_or_path``: a path (relative ones are taken from the folder ``base``, or from the current
    directory when ``base`` is None; with a ``base`` the result is absolute, as campaign workers
    may run elsewhere) or the name of a bundled file of ``kind``. An existing path wins. Anything
    else raises one :class:`ConfigError` listing the bundled names.
    """
    if kind not in _FOLDERS:
        raise ValueError(f"unknown kind {kind!r}; choose from {', '.join(KINDS)}")
    text = str(name_or_path)
    path = Path(text).expanduser()
    if base is not None and not path.is_absolute():
        path = (Path(base) / path).resolve()
    if path.exists():  # a folder or an unreadable file: the reader reports what is wrong with it
        return path
    folder = _FOLDERS[kind]
    if folder is not None and _is_name(text) and (folder / f"{text}.toml").is_file():
        return folder / f"{text}.toml"
    raise _not_found(kind, path)


def resolve_subject(name_or_path: str | Path, base: Path | None = None) -> Path:
    """A subject TOML file by path or bundled name (``example``, ``small``, ``fatigue_prone``)."""
    return resolve("subject", name_or_path, base)


def resolve_scenario(name_or_path: str | Path, base: Path | None = None) -> Path:
    """A scenario TOML file by path or bundled name (``paper``, ``uncertain_person``,
    ``walking``)."""
    return resolve("scenario", name_or_path, base)


def resolve_session(name_or_path: str | Path, base: Path | None = None) -> Path:
    """A session TOML file by path or bundled name (``fatigue``, ``obstacles``)."""
    return resolve("session", name_or_path, base)


def resolve_protocol(name_or_path: str | Path, base: Path | None = None) -> Path:
    """A calibration protocol TOML file by path or bundled name (``default``)."""
    return resolve("calibration", name_or_path, base)


def resolve_campaign(name_or_path: str | Path, base: Path | None = None) -> Path:
    """A campaign spec by path or bundled name (``default``, ``mismatch``, ``subjects``)."""
    return resolve("campaign", name_or_path, base)


def bundled_path(kind: str, name: str) -> Path:
    """The bundled file ``name`` of ``kind``; :class:`ConfigError` listing the names if none."""
    folder = _FOLDERS[kind]
    if folder is None or not _is_name(name) or not (folder / f"{name}.toml").is_file():
        raise _not_found(kind, Path(name))
    return folder / f"{name}.toml"


def subject_path(name: str = "example") -> Path:
    """A bundled subject file by name (``example``, ``small``, ``fatigue_prone``)."""
    return bundled_path("subject", name)


def campaign_path(name: str = "default") -> Path:
    """A bundled campaign spec by name (``default``, ``mismatch``, ``subjects``)."""
    return bundled_path("campaign", name)


def describe(path: Path) -> str:
    """One line about a TOML file: the first sentence of its leading comment, else its
    ``[subject] name``, shortened to one terminal line."""
    text = path.read_text(encoding="utf-8")
    comment: list[str] = []
    for line in text.splitlines():
        stripped = line.strip()
        if stripped.startswith("#"):
            comment.append(stripped.lstrip("#").strip())
        elif stripped or comment:  # the leading comment ends at a blank line or the first key
            break
    about = " ".join(c for c in comment if c)
    if not about:
        try:
            name = tomllib.loads(text).get("subject", {}).get("name")
        except tomllib.TOMLDecodeError:
            name = None
        about = f"subject {name}" if isinstance(name, str) else ""
    first = re.split(r"(?<=[.!?])\s", about, maxsplit=1)[0]
    return textwrap.shorten(first, _DESCRIPTION_CHARS, placeholder=" …") if first else ""


def bundled() -> list[Bundled]:
    """Every bundled subject, scenario, campaign spec, session and calibration protocol, in that
    order and by name."""
    found: list[Bundled] = []
    for kind in KINDS:
        for name in bundled_names(kind):
            path = bundled_path(kind, name)
            found.append(Bundled(kind, name, path, describe(path)))
    return found


def example_robot_data_urdf(robot: str = "human_description/robots/human.urdf") -> Path:
    """A URDF shipped by the ``example-robot-data`` wheel (installed under ``cmeel.prefix``)."""
    # Located through the wheel's own metadata, so any install location works (a venv, --user,
    # a folder on sys.path), not only this interpreter's site-packages.
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        raise FileNotFoundError("example-robot-data is not installed; pip install "
                                "example-robot-data") from None
    path = Path(str(dist.locate_file(f"cmeel.prefix/share/example-robot-data/robots/{robot}")))
    if not path.is_file():
        raise FileNotFoundError(f"example-robot-data URDF {robot!r} not found at {path}")
    return path


# The human model of example-robot-data: Y-up, X-forward (ISB), sagittal joints about Z.
HUMAN_LEFT_LEG = {
    "joints": ("left_hip_Z", "left_knee_Z", "left_ankle_Z"),
    "endpoint_frame": "left_foot",
    "endpoint_offset_m": (0.17, -0.07, 0.0),  # toe tip in the foot frame (estimate)
    "forward_axis": "x",
    "up_axis": "y",
    "joint_signs": (1.0, 1.0, -1.0),  # its ankle axis is dorsiflexion-positive
}
