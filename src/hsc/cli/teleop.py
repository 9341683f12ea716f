"""``hsc teleop``: drive arm A in a browser (the local web app)."""

from __future__ import annotations

import argparse
import sys

from hsc.cli.common import AUTONOMY_HELP, PARAMS_HELP, autonomy_level, layout_system, port, with_autonomy
from hsc.param_sets import resolve_params

EXAMPLES: dict[str, tuple[str, ...]] = {
    "teleop": ("hsc teleop", "hsc teleop --condition SH --ghost", "hsc teleop --layout cell.toml"),
}


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """``hsc teleop``."""
    teleop = sub.add_parser("teleop", help="drive arm A yourself in a browser (local web app, docs/teleop.md)")
    teleop.add_argument("--condition", default="SHR", help="SHR, SH, SR, S, THR, TH, TR or T (default SHR)")
    teleop.add_argument("--port", type=port, default=8080,
                        help="HTTP port 1-65535 (default 8080; the next free one if taken)")
    teleop.add_argument("--host", default=None, metavar="ADDR",
                        help="serve on ADDR instead of 127.0.0.1 (prints a warning; the token is required)")
    teleop.add_argument("--no-token", action="store_true",
                        help="serve without the access token (loopback only; Origin and Host are still checked)")
    teleop.add_argument("--params", metavar="SET|FILE", help=PARAMS_HELP + " to start from (only read)")
    teleop.add_argument("--autonomy", type=autonomy_level, metavar="LEVEL", help=AUTONOMY_HELP)
    teleop.add_argument("--layout", help="scene layout TOML (default: the paper scene; hsc layout init writes one)")
    teleop.add_argument("--params-dir", metavar="DIR",
                        help="folder the page saves parameter files into, new files only (default ./params)")
    teleop.add_argument("--ghost", action="store_true", help="start with the simulated operator driving")
    teleop.add_argument("--spacemouse", action="store_true", help="drive with a SpaceMouse (extra [spacemouse])")
    teleop.add_argument("--subject", type=int, default=0, help="simulated participant of --ghost (default 0)")
    teleop.add_argument("--seed", type=int, default=0, help="population seed of --ghost (default 0)")
    teleop.add_argument("--control-hz", type=float, default=100.0, help="control rate [Hz] (default 100)")
    teleop.add_argument("--watchdog-timeout", type=float, default=None,
                        help="longest silence of the browser holding the handle [s] (default 0.25, at most 2, never "
                        "below one control period)")  # hsc.teleop.config: DEFAULT_ and MAX_WATCHDOG_TIMEOUT
    teleop.add_argument("--stop-b-on-loss", action="store_true",
                        help="also stop arm B while nobody drives (default: B stays autonomous)")
    teleop.add_argument("--no-camera", action="store_true", help="no rendered camera image (drawn picture only)")
    teleop.add_argument("--duration", type=float, default=None, help="stop after this many seconds (scripts)")
    teleop.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import time
    from pathlib import Path

    from hsc.conditions import Condition
    from hsc.sim.config import SimRates
    from hsc.teleop.access import LOOPBACK_HOSTS
    from hsc.teleop.config import TeleopConfig
    from hsc.teleop.session import TeleopSession
    from hsc.validation import require_positive

    Condition.parse(args.condition)  # a bad name fails before anything is built
    if args.duration is not None:
        require_positive("hsc teleop", "--duration", args.duration)
    try:
        from hsc.teleop.app import TeleopApp
    except ImportError as exc:
        print(f"hsc teleop: error: the web app needs the viser package ({exc}); pip install 'viser>=1.1,<1.2'",
              file=sys.stderr)
        return 2
    host = args.host or "127.0.0.1"
    if host not in LOOPBACK_HOSTS:
        if args.no_token:
            print(f"hsc teleop: error: --no-token only on loopback; {host} is reachable from other machines",
                  file=sys.stderr)
            return 2
        print(f"hsc teleop: WARNING: serving on {host}, not only this machine: whoever learns the URL with "
              "its token (sent unencrypted, plain HTTP) can drive the simulated arms and save parameter files",
              file=sys.stderr)
    params, param_set = with_autonomy(*resolve_params(args.params), args.autonomy)
    params_dir = Path(args.params_dir) if args.params_dir else Path.cwd() / "params"
    config = TeleopConfig(condition=args.condition, params=params, rates=SimRates(control_hz=args.control_hz),
                          watchdog_timeout=args.watchdog_timeout, stop_b_on_loss=args.stop_b_on_loss,
                          subject=args.subject, seed=args.seed)
    session = TeleopSession(config, layout_system(args.layout, params) if args.layout else None)
    app = TeleopApp(session, host=host, port=args.port, params_dir=params_dir, token=not args.no_token,
                    params_file=time.strftime("teleop-%Y%m%d-%H%M%S.toml"),
                    camera_image=False if args.no_camera else None, spacemouse=args.spacemouse)
    if args.ghost:
        session.set_ghost(True)
    app.start()
    layout_name = session.system.layout.name if session.system.layout is not None else "none"
    print(f"hsc teleop: condition {session.condition.name}, layout {layout_name}, parameters {param_set}, "
          f"open {app.url} in a browser "
          "(Ctrl-C stops)")
    try:
        end = None if args.duration is None else time.monotonic() + args.duration
        while end is None or time.monotonic() < end:
            time.sleep(0.2)
            if app.loop.error:
                print(f"hsc teleop: control loop failed:\n{app.loop.error}", file=sys.stderr)
                return 1
    except KeyboardInterrupt:
        pass
    finally:
        app.stop()
    print(f"hsc teleop: stopped after {app.loop.ticks} control ticks ({app.loop.overruns} late)")
    return 0
