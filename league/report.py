"""The Elo leaderboard of a league run.

    python -m league.report RUN_DIR [--bootstrap N] [--min-games N]

Reads RUN_DIR/league.db read-only (safe while the run is still writing it),
fits the batch ratings over every match with bootstrap intervals, prints the
table, and writes RUN_DIR/leaderboard.md, RUN_DIR/elo.png and
RUN_DIR/payoff.png. A missing, empty or corrupt store is one line naming the
file, and exit status 2.

**Who is rated.** Every match the learner played is credited to the policy
version that played it (the store keeps each match's version): to the
snapshot nearest that version, so a snapshot's rating rests on games played
by its own weights or their close neighbours, and the versions after the
newest snapshot to ``learner``, the newest version. Snapshots also play as
themselves (past selves in training, their evaluation rounds against the BT
levels). Mirror matches (the learner against itself) are in the history but
rate nobody.

The columns are those of the rating lists (BayesElo, CCRL): Elo with its
95% interval, games, score, draws, the average rating of the opponents, the
wins/draws/losses against each BT level and the frames each version had
trained; a player with fewer than ``--min-games`` rated games is
``unrated``. Since every version's interval shares the uncertainty of the
whole chain, the likelihood of superiority between consecutive versions (the
share of joint bootstrap fits in which the newer one is above) says more
about progress than two overlapping intervals. A payoff matrix gives the
score of every player against every other (as AlphaStar keeps it).
"""

from __future__ import annotations

import dataclasses
import math
import re
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from league.cli import ArgumentParser
from league.elo import bootstrap_ratings, fit_ratings, interval, superiority
from league.store import LeagueStore, StoredMatch, PlayerRecord, StoreError

DB_NAME = "league.db"
MIN_GAMES = 10  # rated games below which a player is listed as unrated
LEGEND = ("A win scores 1, a draw 0.5 and a loss 0 (the training reward is harsher on a draw, -25, "
          "than on a loss; the ratings keep the chess convention).")


def snapshot_version(player: PlayerRecord) -> int | None:
    """The learner's update count whose weights a snapshot holds (meta ``version``, or its name ``snap-<n>``)."""
    if player.kind != "snapshot":
        return None
    if "version" in player.meta:
        return int(player.meta["version"])
    found = re.fullmatch(r"snap-(\d+)", player.name)
    return int(found.group(1)) if found else None


def version_owners(players: list[PlayerRecord]) -> tuple[list[int], list[str], str | None]:
    """(snapshot versions in order, their names, the learner's name) behind :func:`credited`."""
    snaps = sorted((v, p.name) for p in players if (v := snapshot_version(p)) is not None)
    learner = next((p.name for p in players if p.kind == "learner"), None)
    return [v for v, _ in snaps], [n for _, n in snaps], learner


def credit(version: int | None, versions: list[int], names: list[str], learner: str) -> str:
    """The rated player of the learner's policy version ``version``: the snapshot nearest it (the later
    one on a tie); past the midpoint after the newest snapshot (one snapshot interval on), the learner."""
    if version is None or not versions:
        return learner
    gap = versions[-1] - (versions[-2] if len(versions) > 1 else 0)
    if version >= versions[-1] + gap / 2:
        return learner
    i = int(np.argmin([abs(version - v) - 1e-9 * v for v in versions]))
    return names[i]


def credited(players: list[PlayerRecord], matches: list[StoredMatch]) -> list[StoredMatch]:
    """The matches with the learner's side renamed after the version that played (:func:`credit`)."""
    versions, names, learner = version_owners(players)
    out = []
    for m in matches:
        if learner is not None and m.version is not None and learner in (m.player_a, m.player_b):
            owner = credit(m.version, versions, names, learner)
            m = dataclasses.replace(m, player_a=owner if m.player_a == learner else m.player_a,
                                    player_b=owner if m.player_b == learner else m.player_b)
        out.append(m)
    return out


def fitted_ratings(players: list[PlayerRecord], matches: list[StoredMatch]) -> dict[str, float]:
    """The batch fit of every player (NaN without a rated game), each learner match credited to its version."""
    results = [m.as_result() for m in credited(players, matches) if m.rated]
    return fit_ratings(results, {p.name: p.anchored_rating for p in players if p.anchored},
                       players=[p.name for p in players])


@dataclass
class Row:
    player: PlayerRecord
    rating: float  # NaN: no rated game
    low: float
    high: float
    wins: int
    draws: int
    losses: int
    vs_bt: dict[str, float | None]  # score against each BT level (None: never played)
    vs_bt_wdl: dict[str, tuple[int, int, int]] = field(default_factory=dict)
    opponents: float = math.nan  # average rating of the opponents, game-weighted
    frames: int = 0  # frames trained (snapshots and the learner)
    rated: bool = True  # at least the report's minimum of rated games
    lower_bound: bool = False  # above every BT level: only its interval's low end is reported

    @property
    def games(self) -> int:
        return self.wins + self.draws + self.losses

    @property
    def score(self) -> float:
        return (self.wins + 0.5 * self.draws) / self.games if self.games else math.nan


@dataclass
class Board:
    """Everything the report shows."""

    rows: list[Row]
    samples: dict[str, np.ndarray]  # joint bootstrap ratings per player
    payoff: dict[tuple[str, str], tuple[float, int]]  # (row player, column player) -> (score of row, games)
    matches: int  # every match stored
    mirror: int  # mirror matches among them
    frames: int  # the most frames trained of any match
    last_played: float | None = None  # when the latest match was stored

    def superiority(self) -> list[tuple[str, str, float]]:
        """(older, newer, likelihood that newer is above older) of each consecutive pair of the learner's
        versions with rated games: the snapshots in order of frames, then the learner."""
        chain = sorted((r for r in self.rows if r.player.kind in ("snapshot", "learner") and r.games),
                       key=lambda r: (r.player.kind == "learner", r.frames))
        return [(a.player.name, b.player.name,
                 superiority(self.samples[b.player.name], self.samples[a.player.name])
                 if a.player.name in self.samples and b.player.name in self.samples else math.nan)
                for a, b in zip(chain, chain[1:])]


def leaderboard(players: list[PlayerRecord], matches: list[StoredMatch], bootstrap: int = 200,
                seed: int = 0, min_games: int = MIN_GAMES) -> list[Row]:
    """One row per player, best batch rating first, unrated ones last; mirror matches left out."""
    return board(players, matches, bootstrap, seed, min_games).rows


def board(players: list[PlayerRecord], matches: list[StoredMatch], bootstrap: int = 200, seed: int = 0,
          min_games: int = MIN_GAMES) -> Board:
    """The leaderboard, the joint bootstrap samples and the payoff table of a store's players and matches."""
    mirror = sum(not m.rated for m in matches)
    frames = max((m.frames for m in matches), default=0)
    games = [m for m in credited(players, matches) if m.rated]
    anchors = {p.name: p.anchored_rating for p in players if p.anchored}
    results = [m.as_result() for m in games]
    ratings = fit_ratings(results, anchors, players=[p.name for p in players])
    samples = bootstrap_ratings(results, anchors, samples=bootstrap, seed=seed) if bootstrap else {}
    bt_names = [p.name for p in players if p.kind == "bt"]
    payoff: dict[tuple[str, str], list[float]] = {}
    for m in games:
        for a, b, s in ((m.player_a, m.player_b, m.score_a), (m.player_b, m.player_a, 1.0 - m.score_a)):
            cell = payoff.setdefault((a, b), [0.0, 0])
            cell[0] += s
            cell[1] += 1
    rows = []
    for p in players:
        w = d = l = 0
        wdl = {b: [0, 0, 0] for b in bt_names}
        opponents = []
        for m in games:
            if p.name not in (m.player_a, m.player_b):
                continue
            score = m.score_a if m.player_a == p.name else 1.0 - m.score_a
            other = m.player_b if m.player_a == p.name else m.player_a
            w, d, l = w + (score == 1.0), d + (score == 0.5), l + (score == 0.0)
            opponents.append(ratings[other])
            if other in wdl:
                wdl[other][0 if score == 1.0 else (1 if score == 0.5 else 2)] += 1
        rating = ratings[p.name]
        low, high = interval(samples[p.name]) if p.name in samples else (rating, rating)
        if math.isfinite(rating):  # a percentile interval of a skewed fit may leave the point out: widen it
            low, high = min(low, rating), max(high, rating)
        vs = {b: ((c[0] + 0.5 * c[1]) / sum(c) if sum(c) else None) for b, c in wdl.items()}
        # the learner, the newest version, at the frames it has reached
        row_frames = max([m.frames for m in games if p.name in (m.player_a, m.player_b)] + [frames]) \
            if p.kind == "learner" else p.frames
        rows.append(Row(p, rating, low, high, w, d, l, vs, {b: tuple(c) for b, c in wdl.items()},
                        float(np.mean(opponents)) if opponents else math.nan, row_frames,
                        rated=(w + d + l) >= min_games and math.isfinite(rating)))
    top_bt = max((r.rating for r in rows if r.player.kind == "bt" and math.isfinite(r.rating)), default=math.nan)
    for r in rows:  # beyond every level, the fit extrapolates: only the lower end is evidence
        r.lower_bound = r.player.kind != "bt" and math.isfinite(top_bt) and r.rating > top_bt
    rows.sort(key=lambda r: (not r.rated, -(r.rating if math.isfinite(r.rating) else -math.inf)))
    return Board(rows, samples, {k: (v[0] / v[1], v[1]) for k, v in payoff.items()}, len(matches), mirror, frames)


def elo_cell(r: Row) -> str:
    if not r.rated:
        return "unrated"
    return f">= {r.low:.0f}" if r.lower_bound else f"{r.rating:.0f}"


def interval_cell(r: Row) -> str:
    if not r.rated:
        return "-"
    if r.lower_bound:
        return f"above every BT level (fit {r.rating:.0f})"
    return f"+{r.high - r.rating:.0f} / -{r.rating - r.low:.0f}"


def _percent(x: float) -> str:
    return "-" if not math.isfinite(x) else f"{100 * x:.0f}%"


def columns(b: Board) -> list[str]:
    bts = list(b.rows[0].vs_bt) if b.rows else []
    return (["player", "kind", "Elo", "95% interval", "games", "score", "draws", "avg opp"]
            + [f"vs {n} W/D/L" for n in bts] + ["frames"])


def cells(r: Row) -> list[str]:
    kind = r.player.kind + (" (anchor)" if r.player.anchored else "") + (" (retired)" if r.player.retired else "")
    draws = r.draws / r.games if r.games else math.nan
    return ([r.player.name, kind, elo_cell(r), interval_cell(r), str(r.games), _percent(r.score), _percent(draws),
             "-" if not math.isfinite(r.opponents) else f"{r.opponents:.0f}"]
            + ["-" if not sum(wdl) else "/".join(map(str, wdl)) for wdl in r.vs_bt_wdl.values()]
            + [f"{r.frames:,}" if r.player.kind in ("snapshot", "learner") else "-"])


def header(b: Board) -> str:
    last = "never" if b.last_played is None else time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(b.last_played))
    share = f"{100 * b.mirror / b.matches:.0f}%" if b.matches else "-"
    return f"{b.frames:,} frames, {b.matches} matches ({share} mirror, not rated), last match {last}"


def markdown(b: Board, min_games: int = MIN_GAMES) -> str:
    """leaderboard.md: the header, the table, the legend, superiority and the payoff matrix."""
    head = columns(b)
    lines = [header(b), "", "| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    lines += ["| " + " | ".join(cells(r)) + " |" for r in b.rows]
    lines += ["", LEGEND,
              f"Unrated: fewer than {min_games} rated games. `>= N`: above every BT level, where the fit "
              "extrapolates; N is the low end of its 95% interval.",
              "The learner's matches count for the version that played them (the nearest snapshot; "
              "`learner` is the newest version)."]
    pairs = b.superiority()
    if pairs:
        lines += ["", "## Likelihood of superiority", "",
                  "The share of joint bootstrap fits in which each version is above the one before.", "",
                  "| older | newer | LOS |", "| --- | --- | --- |"]
        lines += [f"| {a} | {n} | {_percent(los)} |" for a, n, los in pairs]
    names = payoff_players(b)
    if names:
        lines += ["", "## Payoff", "", "Score of the row player against the column player (games).", "",
                  "| | " + " | ".join(names) + " |", "|" + " --- |" * (len(names) + 1)]
        for a in names:
            row = [f"{100 * b.payoff[a, o][0]:.0f}% ({b.payoff[a, o][1]})" if (a, o) in b.payoff else "-"
                   for o in names]
            lines.append(f"| {a} | " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n"


def payoff_players(b: Board) -> list[str]:
    """The players of the payoff matrix, every one with a rated game: the others (BT levels) by rating,
    then the learner's versions by frames trained, the learner last."""
    played = [r for r in b.rows if r.games]
    versions = sorted((r for r in played if r.player.kind in ("snapshot", "learner")),
                      key=lambda r: (r.player.kind == "learner", r.frames))
    names = [r.player.name for r in versions]
    return [r.player.name for r in played if r.player.name not in names] + names


def plot_ratings(rows: list[Row], path: Path) -> dict[str, list[str]]:
    """Each snapshot's rating against frames trained with its 95% interval (a lower bound above every
    BT level), the learner as its own marker at its frames, the BT levels as labelled bands (rating and
    interval); players without games are not drawn, unrated ones hollow. Returns the names drawn as
    ``snapshots``, ``learner`` and ``bands``."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4.5))
    drawn = [r for r in rows if r.games and math.isfinite(r.rating)]
    shown: dict[str, list[str]] = {"snapshots": [], "learner": [], "bands": []}
    for r in drawn:
        if r.player.kind not in ("snapshot", "learner"):
            shown["bands"].append(r.player.name)
            ax.axhspan(r.low, r.high, color="grey", alpha=0.15, linewidth=0)
            ax.axhline(r.rating, linestyle="--", linewidth=1, color="grey")
            # labels of levels in turn at the left and the right, so close levels stay readable
            right = len(shown["bands"]) % 2 == 0
            ax.annotate(r.player.name, (1.0 if right else 0.0, r.rating), xycoords=("axes fraction", "data"),
                        textcoords="offset points", xytext=(-3 if right else 3, 2), fontsize=8, color="dimgrey",
                        ha="right" if right else "left")
    snaps = sorted((r for r in drawn if r.player.kind == "snapshot"), key=lambda r: r.frames)
    if snaps:
        x = np.array([r.frames for r in snaps])
        y = np.array([r.rating for r in snaps])
        below = np.maximum(0.0, [r.rating - r.low for r in snaps])
        above = np.array([0.0 if r.lower_bound else max(0.0, r.high - r.rating) for r in snaps])
        ax.plot(x, y, color="C0", linewidth=1)
        ax.errorbar(x, y, yerr=[below, above], fmt="none", ecolor="C0", capsize=3)
        for r, xi, yi in zip(snaps, x, y):
            ax.plot(xi, yi, marker="^" if r.lower_bound else "o", color="C0",
                    markerfacecolor="C0" if r.rated else "white", linestyle="none")
        ax.plot([], [], marker="o", color="C0", linestyle="-", label="snapshots (^: lower bound)")
        shown["snapshots"] = [r.player.name for r in snaps]
    for r in drawn:
        if r.player.kind == "learner":
            shown["learner"].append(r.player.name)
            ax.errorbar([r.frames], [r.rating], yerr=[[max(0.0, r.rating - r.low)],
                                                      [0.0 if r.lower_bound else max(0.0, r.high - r.rating)]],
                        marker="*", markersize=12, color="C3", capsize=3, linestyle="none",
                        markerfacecolor="C3" if r.rated else "white", label="learner (newest version)")
    ax.set_xlabel("frames trained")
    ax.set_ylabel("Elo (batch fit, 95% interval)")
    ax.set_title("League ratings")
    if snaps or any(r.player.kind == "learner" for r in drawn):
        ax.legend(loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return shown


def plot_payoff(b: Board, path: Path) -> None:
    """The payoff matrix as a heat map: the row player's score against the column player."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = payoff_players(b)
    n = max(len(names), 1)
    grid = np.full((len(names), len(names)), np.nan)
    for i, a in enumerate(names):
        for j, o in enumerate(names):
            if (a, o) in b.payoff:
                grid[i, j] = b.payoff[a, o][0]
    fig, ax = plt.subplots(figsize=(2 + 0.6 * n, 1.5 + 0.5 * n))
    image = ax.imshow(grid, cmap="RdYlGn", vmin=0.0, vmax=1.0)
    for i in range(len(names)):
        for j in range(len(names)):
            if np.isfinite(grid[i, j]):
                ax.text(j, i, f"{100 * grid[i, j]:.0f}", ha="center", va="center", fontsize=7)
    ax.set_xticks(range(len(names)), names, rotation=60, ha="right", fontsize=8)
    ax.set_yticks(range(len(names)), names, fontsize=8)
    ax.set_title("Payoff: score of row vs column (%)")
    fig.colorbar(image, ax=ax, fraction=0.04)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def read_board(run_dir: str | Path, bootstrap: int = 200, min_games: int = MIN_GAMES) -> Board:
    """The board of a run's store, read read-only (StoreError when missing, empty or corrupt)."""
    with LeagueStore(Path(run_dir) / DB_NAME, readonly=True) as store:
        players, matches, last = store.players(), store.matches(), store.last_played()
    b = board(players, matches, bootstrap=bootstrap, min_games=min_games)
    b.last_played = last
    return b


def report(run_dir: str | Path, bootstrap: int = 200, min_games: int = MIN_GAMES) -> list[Row]:
    """Write RUN_DIR/leaderboard.md, elo.png and payoff.png; return the rows."""
    b = read_board(run_dir, bootstrap, min_games)
    write(b, Path(run_dir), min_games)
    return b.rows


def write(b: Board, run_dir: Path, min_games: int = MIN_GAMES) -> None:
    """The report's files in ``run_dir``: leaderboard.md, elo.png and payoff.png."""
    (run_dir / "leaderboard.md").write_text(markdown(b, min_games=min_games))
    plot_ratings(b.rows, run_dir / "elo.png")
    plot_payoff(b, run_dir / "payoff.png")


def main(argv: list[str] | None = None) -> None:
    parser = ArgumentParser("league.report", __doc__)
    parser.add_argument("run_dir", help="a league run's directory (holds league.db)")
    parser.add_argument("--bootstrap", type=int, default=200, help="resampled histories for the intervals")
    parser.add_argument("--min-games", type=int, default=MIN_GAMES, help="rated games below which a player is unrated")
    args = parser.parse_args(argv)
    for flag, value in (("--bootstrap", args.bootstrap), ("--min-games", args.min_games)):
        if value < 0:
            parser.error(f"{flag}={value}: expected a count >= 0")
    run_dir = Path(args.run_dir)
    try:
        b = read_board(run_dir, args.bootstrap, args.min_games)
    except StoreError as err:
        print(f"league.report: {err}", file=sys.stderr)
        sys.exit(2)
    write(b, run_dir, args.min_games)
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"Elo leaderboard: {run_dir}", caption=header(b))
    for col in columns(b):
        table.add_column(col, justify="left" if col in ("player", "kind") else "right", no_wrap=True)
    body = [cells(r) for r in b.rows]
    for row in body:
        table.add_row(*row)
    # as wide as the table needs, whatever the terminal: no name or number is ever cut
    widths = [max(len(c) for c in column) for column in zip(columns(b), *body)]
    console = Console()
    console.width = max(console.width, sum(widths) + 3 * len(widths) + 1)
    console.print(table)
    for older, newer, los in b.superiority():
        console.print(f"superiority {newer} over {older}: {_percent(los)}")
    console.print(LEGEND)
    print(f"wrote {run_dir / 'leaderboard.md'}, {run_dir / 'elo.png'} and {run_dir / 'payoff.png'}")
    print(f"next: python -m league.evaluate policy:{args.run_dir} --opponent bt_medium   # the newest weights "
          "against a stronger level")


if __name__ == "__main__":
    main()
