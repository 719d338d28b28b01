"""The Elo leaderboard of a league run.

    python -m league.report RUN_DIR [--bootstrap N]

Reads RUN_DIR/league.db (safe while the run is still writing it), fits the
batch ratings over every match with bootstrap intervals, prints the table,
and writes RUN_DIR/leaderboard.md and RUN_DIR/elo.png. Mirror matches (the
learner against itself) are in the history but not in the table: they rate
nobody.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from league.cli import ArgumentParser
from league.elo import bootstrap_intervals, fit_ratings
from league.store import LeagueStore, MatchRecord, PlayerRecord

DB_NAME = "league.db"


@dataclass
class Row:
    player: PlayerRecord
    rating: float
    low: float
    high: float
    wins: int
    draws: int
    losses: int
    vs_bt: dict[str, float | None]

    @property
    def games(self) -> int:
        return self.wins + self.draws + self.losses


def leaderboard(players: list[PlayerRecord], matches: list[MatchRecord], bootstrap: int = 200,
                seed: int = 0) -> list[Row]:
    """One row per player, best batch rating first; mirror matches left out."""
    matches = [m for m in matches if m.rated]
    anchors = {p.name: p.anchored_rating for p in players if p.anchored}
    results = [m.as_result() for m in matches]
    ratings = fit_ratings(results, anchors, players=[p.name for p in players])
    intervals = bootstrap_intervals(results, anchors, samples=bootstrap, seed=seed) if bootstrap else {}
    bt_names = [p.name for p in players if p.kind == "bt"]
    rows = []
    for p in players:
        w = d = l = 0
        vs: dict[str, list[float]] = {b: [] for b in bt_names}
        for m in matches:
            if p.name not in (m.player_a, m.player_b):
                continue
            score = m.score_a if m.player_a == p.name else 1.0 - m.score_a
            other = m.player_b if m.player_a == p.name else m.player_a
            w, d, l = w + (score == 1.0), d + (score == 0.5), l + (score == 0.0)
            if other in vs:
                vs[other].append(score)
        low, high = intervals.get(p.name, (ratings[p.name], ratings[p.name]))
        rows.append(Row(p, ratings[p.name], low, high, w, d, l,
                        {b: (sum(s) / len(s) if s else None) for b, s in vs.items()}))
    return sorted(rows, key=lambda r: -r.rating)


def markdown(rows: list[Row], mirror_matches: int = 0) -> str:
    bts = list(rows[0].vs_bt) if rows else []
    head = ["player", "kind", "Elo", "95% interval", "games", "W/D/L"] + [f"vs {b}" for b in bts]
    lines = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    for r in rows:
        anchored = " (anchor)" if r.player.anchored else ""
        cells = [r.player.name, r.player.kind + anchored, f"{r.rating:.0f}", f"{r.low:.0f} - {r.high:.0f}",
                 str(r.games), f"{r.wins}/{r.draws}/{r.losses}"]
        cells += ["-" if r.vs_bt[b] is None else f"{100 * r.vs_bt[b]:.0f}%" for b in bts]
        lines.append("| " + " | ".join(cells) + " |")
    if mirror_matches:
        lines.append(f"\n{mirror_matches} mirror matches (the learner against itself, not rated).")
    return "\n".join(lines) + "\n"


def plot_ratings(rows: list[Row], path: Path) -> None:
    """Rating of each snapshot against frames trained, BT anchors as lines."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4.5))
    learners = sorted((r for r in rows if r.player.kind in ("snapshot", "learner")), key=lambda r: r.player.frames)
    if learners:
        x = [r.player.frames for r in learners]
        y = [r.rating for r in learners]
        err = [[r.rating - r.low for r in learners], [r.high - r.rating for r in learners]]
        ax.errorbar(x, y, yerr=err, marker="o", capsize=3, label="learner snapshots")
    for r in rows:
        if r.player.kind in ("bt", "random"):
            ax.axhline(r.rating, linestyle="--", linewidth=1, color="grey")
            ax.annotate(r.player.name, (0, r.rating), textcoords="offset points", xytext=(2, 2), fontsize=8)
    ax.set_xlabel("frames trained")
    ax.set_ylabel("Elo (batch fit, 95% interval)")
    ax.set_title("League ratings")
    ax.legend(loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def report(run_dir: str | Path, bootstrap: int = 200) -> list[Row]:
    run_dir = Path(run_dir)
    db = run_dir / DB_NAME
    if not db.exists():
        raise FileNotFoundError(f"{db} not found: RUN_DIR must be a league run's directory")
    with LeagueStore(db) as store:
        players, matches = store.players(), store.matches()
    rows = leaderboard(players, matches, bootstrap=bootstrap)
    (run_dir / "leaderboard.md").write_text(markdown(rows, sum(not m.rated for m in matches)))
    plot_ratings(rows, run_dir / "elo.png")
    return rows


def main(argv: list[str] | None = None) -> None:
    parser = ArgumentParser("league.report", __doc__)
    parser.add_argument("run_dir")
    parser.add_argument("--bootstrap", type=int, default=200, help="resampled histories for the intervals")
    args = parser.parse_args(argv)
    try:
        rows = report(args.run_dir, args.bootstrap)
    except FileNotFoundError as err:
        parser.error(str(err))
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"Elo leaderboard: {args.run_dir}")
    bts = list(rows[0].vs_bt) if rows else []
    for col in ["player", "kind", "Elo", "95% interval", "games", "W/D/L"] + [f"vs {b}" for b in bts]:
        table.add_column(col, justify="right" if col not in ("player", "kind") else "left")
    for r in rows:
        table.add_row(r.player.name, r.player.kind, f"{r.rating:.0f}", f"{r.low:.0f} - {r.high:.0f}", str(r.games),
                      f"{r.wins}/{r.draws}/{r.losses}",
                      *["-" if r.vs_bt[b] is None else f"{100 * r.vs_bt[b]:.0f}%" for b in bts])
    Console().print(table)
    print(f"wrote {Path(args.run_dir) / 'leaderboard.md'} and {Path(args.run_dir) / 'elo.png'}")
    print(f"next: python -m league.evaluate policy:{args.run_dir} --opponent bt_medium   # the newest weights "
          "against a stronger level")


if __name__ == "__main__":
    main()
