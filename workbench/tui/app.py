"""``hecg-tui``: the Textual workbench.

``hecg-tui [--task ID] [episode options of hecg run]`` opens a live session (a task picker
when no ``--task`` is given; ``--world ideal|realistic|PATH.toml`` as for ``hecg run``, the
world's name shown beside the task when it is not ``ideal``); ``hecg-tui replay SESSION``
opens a recorded one; ``hecg-tui diff A B`` shows two recorded ones side by side;
``hecg-tui rate CAMPAIGN --rater NAME`` rates a campaign's items one at a time
(``--rater script:FILE.toml`` rates them by stated rules, with no screen).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable, Iterable
from functools import partial
from pathlib import Path

from textual.app import App, SystemCommand
from textual.screen import Screen

from hecg.episodes.episode import EpisodeConfig
from hecg.exceptions import HECGError
from workbench.driver import LiveDriver, ReplayDriver
from workbench.tui.text import PlainNotify, content_markup, visible


class HecgApp(PlainNotify, App):
    """The workbench app.

    Give it a live ``driver``, a ``replay`` driver, or ``start`` (a function from a task id to
    a live driver, used after the task picker).
    """

    CSS_PATH = "app.tcss"
    TITLE = "hecg workbench"

    def __init__(self, driver: LiveDriver | None = None, replay: ReplayDriver | None = None,
                 start: Callable[[str], LiveDriver] | None = None,
                 screenshot_dir: str | Path = ".", fork_dir: str | Path | None = None,
                 env: str = "virtualhome", diff: tuple | None = None,
                 sessions: str | Path | None = None, rate=None):
        super().__init__()
        self.rate = rate        # a workbench.rating.RatingSession: the rating screen
        self.driver, self.replay, self.start = driver, replay, start
        self.diff = diff        # (ReplayDriver a, ReplayDriver b, hecg.research.diff.diff_sessions)
        self.env_name = env     # whose tasks the picker lists
        self.sessions_dir = sessions   # whose recent sessions the picker lists beside
        self.screenshot_dir = Path(screenshot_dir)
        self.fork_dir = fork_dir
        self.started_at = time.perf_counter()
        self.ready_at: float | None = None

    def get_default_screen(self) -> Screen:
        """The live screen itself for a live episode (its first frame the app's first, with
        no empty screen under it to lay out and render before it); else an empty one."""
        if self.diff is None and self.replay is None and self.driver is not None \
                and self.rate is None:
            from workbench.tui.screens.live import LiveScreen

            return LiveScreen(self.driver)
        return super().get_default_screen()

    def on_mount(self) -> None:
        from workbench.tui.screens.picker import TaskPickerScreen
        from workbench.tui.screens.replay import ReplayScreen

        if self.rate is not None:
            from workbench.tui.screens.rate import RatingScreen

            self.push_screen(RatingScreen(self.rate))
        elif self.diff is not None:
            from workbench.tui.screens.diff import DiffScreen

            self.push_screen(DiffScreen(*self.diff))
        elif self.replay is not None:
            self.push_screen(ReplayScreen(self.replay, self.fork_dir))
        elif self.driver is not None:
            pass                # the default screen is the live one
        else:
            self.push_screen(TaskPickerScreen(self.env_name, self.sessions_dir), self._picked)
        self.call_after_refresh(self._mark_ready)

    def _mark_ready(self) -> None:
        self.ready_at = time.perf_counter()

    def _picked(self, task_id: str | Path | None) -> None:
        from workbench.tui.screens.live import LiveScreen
        from workbench.tui.screens.replay import ReplayScreen

        if task_id is None:
            self.exit()
            return
        if isinstance(task_id, Path):      # a recent session: replay it
            try:
                self.replay = ReplayDriver(task_id)
            except HECGError as exc:
                self.notify(str(exc), severity="error")
                return
            self.push_screen(ReplayScreen(self.replay, self.fork_dir))
            return
        try:
            self.driver = self.start(task_id)
        except HECGError as exc:
            self.notify(str(exc), severity="error")
            return
        self.push_screen(LiveScreen(self.driver))

    # -- app-wide actions -------------------------------------------------------------------
    def action_screenshot_svg(self) -> None:
        self.screenshot_dir.mkdir(parents=True, exist_ok=True)
        name = time.strftime("hecg-tui-%Y%m%d-%H%M%S.svg")
        path = self.save_screenshot(name, str(self.screenshot_dir))
        self.notify(f"screenshot: {path}")

    def action_toggle_help(self) -> None:
        if self.screen.query("HelpPanel"):
            self.action_hide_help_panel()
        else:
            self.action_show_help_panel()

    def get_system_commands(self, screen: Screen) -> Iterable[SystemCommand]:
        """Every key of the screen in the command palette as well."""
        yield from super().get_system_commands(screen)
        seen = set()
        for active in screen.active_bindings.values():
            b = active.binding
            if not b.description or b.action in seen:
                continue
            seen.add(b.action)
            # the palette reads titles and help as markup
            yield SystemCommand(content_markup(b.description.capitalize()),
                                content_markup(f"key: {b.key}"),
                                partial(self.call_later, self.run_action, b.action, active.node))

    def on_unmount(self) -> None:
        for d in self._live_drivers():
            deadline = time.perf_counter() + 10
            while d.in_flight and time.perf_counter() < deadline:
                time.sleep(0.01)
            d.close("interrupted")

    def _live_drivers(self) -> list[LiveDriver]:
        from workbench.tui.screens.live import LiveScreen

        out = [s.driver for s in self.screen_stack if isinstance(s, LiveScreen)]
        if self.driver is not None and self.driver not in out:
            out.append(self.driver)
        return out


# -- the command ----------------------------------------------------------------------------
class _Parser(argparse.ArgumentParser):
    def error(self, message: str):
        sys.stderr.write(f"hecg-tui: error: {visible(message)} (see {self.prog} --help)\n")
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    """The live parser: the episode options of ``hecg run`` (built by the same function)."""
    from hecg.cli.main import episode_options
    from hecg.core.policy import VARIANTS

    p = _Parser(prog="hecg-tui", description="The HECG workbench: step a plan graph, inspect "
                "each decision, answer L4 escalations; `hecg-tui replay SESSION` replays one; "
                "`hecg-tui rate CAMPAIGN --rater NAME` rates a campaign's items.")
    p.add_argument("--task", default=None, help="task id (see `hecg tasks`); without it a task "
                   "picker opens")
    episode_options(p)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--variant", default="full", choices=VARIANTS)
    p.add_argument("--threshold-scale", type=float, default=1.0)
    p.add_argument("--sessions", type=Path, default=None, help="session folder (default sessions/)")
    p.add_argument("--no-session", action="store_true", help="do not record a session")
    p.add_argument("--screenshots", type=Path, default=Path("."), help="folder for SVG screenshots")
    return p


def build_replay_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="hecg-tui replay", description="Replay a recorded session: step forward "
                "and back, annotate, fork, export.")
    p.add_argument("session", type=Path)
    p.add_argument("--sessions", type=Path, default=None,
                   help="folder for forked sessions (default: beside SESSION)")
    p.add_argument("--screenshots", type=Path, default=Path("."))
    return p


def build_diff_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="hecg-tui diff", description="Two recorded sessions of one task side by "
                "side, stepping together, the first step where they part marked.")
    p.add_argument("a", type=Path)
    p.add_argument("b", type=Path)
    p.add_argument("--screenshots", type=Path, default=Path("."))
    return p


def build_rate_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="hecg-tui rate", description="Rate a campaign's items one at a time, "
                "blinded: sensible, not sensible or cannot tell (see `hecg rate new`).")
    p.add_argument("campaign", type=Path, metavar="CAMPAIGN")
    p.add_argument("--rater", required=True, metavar="NAME|script:FILE.toml",
                   help="who rates: a name (the ratings go to CAMPAIGN/ratings/NAME.jsonl), or "
                        "rules of a scripted rater, applied with no screen")
    p.add_argument("--screenshots", type=Path, default=Path("."))
    return p


def rate_app(campaign: str | Path, rater: str, screenshot_dir: str | Path = ".") -> HecgApp:
    """The app of ``hecg-tui rate CAMPAIGN --rater NAME``."""
    from workbench.rating import RatingSession

    return HecgApp(rate=RatingSession(campaign, rater), screenshot_dir=screenshot_dir)


def diff_app(a: str | Path, b: str | Path, screenshot_dir: str | Path = ".") -> HecgApp:
    """The app of ``hecg-tui diff A B`` (raises ConfigError when they cannot be aligned)."""
    from hecg.research.diff import diff_sessions

    da, db = ReplayDriver(a), ReplayDriver(b)
    return HecgApp(diff=(da, db, diff_sessions(da.session, db.session)),
                   screenshot_dir=screenshot_dir)


def config_from_args(args: argparse.Namespace, task_id: str, **resolved) -> EpisodeConfig:
    """An EpisodeConfig from parsed options: every field ``hecg run``'s options name
    (``resolved`` replaces some, e.g. the LLM backend chosen once)."""
    fields = {k: getattr(args, k) for k in EpisodeConfig.__dataclass_fields__
              if k != "task_id" and hasattr(args, k)}
    fields.update({k: v for k, v in resolved.items() if k in EpisodeConfig.__dataclass_fields__})
    return EpisodeConfig(task_id, **fields)


def make_app(argv: list[str]) -> HecgApp:
    """Parse ``argv`` and set the app up (raises HECGError on bad input)."""
    if argv[:1] == ["rate"]:
        args = build_rate_parser().parse_args(argv[1:])
        return rate_app(args.campaign, args.rater, args.screenshots)
    if argv[:1] == ["diff"]:
        args = build_diff_parser().parse_args(argv[1:])
        return diff_app(args.a, args.b, args.screenshots)
    if argv[:1] == ["replay"]:
        args = build_replay_parser().parse_args(argv[1:])
        return HecgApp(replay=ReplayDriver(args.session), screenshot_dir=args.screenshots,
                       fork_dir=args.sessions)
    from hecg.envs.world import resolve_world
    from hecg.episodes.llm_setup import llm_options
    from hecg.episodes.registry import check_task

    args = build_parser().parse_args(argv)
    record = not args.no_session
    # the LLM options resolved once, as `hecg run` does (a missing server fails here)
    # and the world profile read once (a bad file fails here, before the app starts)
    llm = {**llm_options(args, resolve=True), "world": resolve_world(args.world)}

    def start(task_id: str) -> LiveDriver:
        check_task(args.env, task_id)
        return LiveDriver.start(config_from_args(args, task_id, **llm), args.sessions,
                                record=record)

    if args.task is None:
        config_from_args(args, "27_2", **llm)   # bad options fail now, not after the picker
        return HecgApp(start=start, screenshot_dir=args.screenshots,
                       env=getattr(args, "env", "virtualhome"),
                       sessions=args.sessions or Path("sessions"))
    return HecgApp(driver=start(args.task), screenshot_dir=args.screenshots)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        if argv[:1] == ["rate"]:
            from hecg.research.rating.scripted import PREFIX, rate_campaign

            args = build_rate_parser().parse_args(argv[1:])
            if args.rater.startswith(PREFIX):   # stated rules: no screen to show
                rater, n = rate_campaign(args.campaign, args.rater)
                print(visible(f"{rater} (scripted): {n} item(s) rated"))
                return 0
        app = make_app(argv)
    except HECGError as exc:
        sys.stderr.write(f"hecg-tui: error: {visible(exc)}\n")
        return exc.exit_code
    try:
        app.run()
    except KeyboardInterrupt:
        pass
    for d in app._live_drivers():
        d.close("interrupted")
        if d.close_problem:
            sys.stderr.write(f"hecg-tui: error: {visible(d.close_problem)}\n")
    if app.driver is not None and app.driver.session_path is not None:
        print(visible(f"session: {app.driver.session_path}"))
    return app.return_code or 0


if __name__ == "__main__":
    sys.exit(main())
