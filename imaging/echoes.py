"""Echoes of a multi-echo MR series: group a series' slices by EchoTime and pick one echo.

A multi-echo acquisition (e.g. a multi-echo spin echo for T2 mapping) can store every echo in
one series, so every slice position holds one image per echo, told apart only by EchoTime
(0018,0081). Such a series is one volume per echo; mixing them is never right, so a series
with several echoes is read only with a choice:

- an ``int`` (or a string of digits): the 1-based echo index, echoes numbered by increasing
  EchoTime among those in the series (``1`` = the shortest TE);
- a string with the unit ``ms``: the EchoTime in ms, matched within ``ECHO_TIME_TOL_MS``
  (``"12.6ms"``, ``"12.6 ms"``).

A bare number with a fraction (``12.6``) is refused: it could be either. Slices without
EchoTime form their own group, listed last.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from pydicom.dataset import Dataset

from myomesh.errors import ImagingError

ECHO_TIME_TOL_MS = 0.05   # a requested EchoTime matches an echo within this
SAME_ECHO_MS = 0.01       # slices whose EchoTimes differ by less are one echo
_TIME = re.compile(r"^\s*(\d+(?:\.\d*)?|\.\d+)\s*ms\s*$", re.IGNORECASE)


@dataclass(frozen=True)
class Echo:
    """One echo of a series: 1-based index, EchoTime (ms, None if absent) and its slices."""

    index: int
    time_ms: float | None
    files: tuple[str, ...]
    headers: tuple[Dataset, ...]

    @property
    def time_text(self) -> str:
        return "no EchoTime" if self.time_ms is None else f"TE {self.time_ms:g} ms"

    @property
    def label(self) -> str:
        return f"echo {self.index}: {self.time_text} ({len(self.files)} images)"


def parse_echo_choice(echo, where) -> int | float | None:
    """``echo`` as a 1-based index (int) or an EchoTime in ms (float); None stays None."""
    if echo is None:
        return None
    if isinstance(echo, int) and not isinstance(echo, bool) and echo >= 1:
        return echo
    if isinstance(echo, str):
        if echo.strip().isdigit() and int(echo) >= 1:
            return int(echo)
        hit = _TIME.match(echo)
        if hit:
            return float(hit.group(1))
    raise ImagingError(f"echo must be a 1-based echo index (1, 2, ...) or an echo time with "
                       f"its unit (e.g. '6.3ms'), found {echo!r}", where=where)


def group_echoes(files, headers) -> list[Echo]:
    """The series' slices (``files`` with their pydicom ``headers``) grouped by EchoTime,
    in increasing EchoTime (slices without one last)."""
    timed, untimed = [], []
    for path, ds in zip(files, headers):
        value = ds.get("EchoTime")
        if value in (None, ""):
            untimed.append((path, ds))
        else:
            timed.append((float(value), path, ds))
    groups: list[list] = []
    for time, path, ds in sorted(timed, key=lambda t: t[0]):
        if groups and time - groups[-1][0][0] < SAME_ECHO_MS:
            groups[-1].append((time, path, ds))
        else:
            groups.append([(time, path, ds)])
    echoes = [Echo(n, g[0][0], tuple(p for _, p, _ in g), tuple(d for _, _, d in g))
              for n, g in enumerate(groups, start=1)]
    if untimed:
        echoes.append(Echo(len(echoes) + 1, None, tuple(p for p, _ in untimed),
                           tuple(d for _, d in untimed)))
    return echoes


def choose_echo(echoes: list[Echo], echo, uid: str, where) -> Echo:
    """The echo ``echo`` asks for (see the module docstring), or the only one.

    A series with several echoes and no choice is an error listing them; so is a choice that
    matches no echo or, by time, several.
    """
    choice = parse_echo_choice(echo, where)
    listing = ", ".join(e.label for e in echoes)
    if choice is None:
        if len(echoes) == 1:
            return echoes[0]
        raise ImagingError(f"series {uid} holds {len(echoes)} echoes{_where_placed(echoes)}: "
                           f"{listing}; choose one with --echo N (1-based index) or "
                           "--echo <TE>ms", where=where)
    if isinstance(choice, int):
        hits = [e for e in echoes if e.index == choice]
    else:
        hits = [e for e in echoes
                if e.time_ms is not None and abs(e.time_ms - choice) <= ECHO_TIME_TOL_MS]
    if len(hits) == 1:
        return hits[0]
    wanted = f"echo {choice}" if isinstance(choice, int) else f"TE {choice:g} ms"
    found = "matches several echoes" if hits else "matches no echo"
    raise ImagingError(f"{wanted} {found} of series {uid}: {listing}", where=where)


def _where_placed(echoes: list[Echo]) -> str:
    """' at each of its N slice positions' when every echo has the same positions, else ''."""
    def positions(e: Echo) -> frozenset:
        return frozenset(tuple(round(float(v), 2) for v in ds.get("ImagePositionPatient") or ())
                         for ds in e.headers)
    first = positions(echoes[0])
    if all(positions(e) == first for e in echoes[1:]):
        return f" at each of its {len(first)} slice positions"
    return ""
