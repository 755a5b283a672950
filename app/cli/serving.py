"""study and serve: many operators on a Dask cluster, and the dashboard in a browser."""

from __future__ import annotations

import sys

from tqdm import tqdm

from app import study, study_manifest
from app.cli.options import CliError, frame_options, read_options, warn
from app.dashboard import server


def cmd_study(args) -> None:
    try:
        manifest = study_manifest.Manifest.load(args.manifest)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    live = sys.stderr.isatty()
    bar = tqdm(total=0, file=sys.stderr, unit="job", disable=not live,
               bar_format="{desc} {n}/{total} jobs|{bar:20}| {elapsed}<{remaining}")
    last = [None]

    def progress(done, failed, running, total):
        text = f"study: {done} done, {failed} failed, {running} running of {total}"
        if live:
            bar.total, bar.n = total, done + failed
            bar.set_description_str(text, refresh=False)
            bar.refresh()
        elif (done, failed) != last[0]:  # a log: one line per finished job
            print(text, file=sys.stderr, flush=True)
            last[0] = (done, failed)

    def on_event(kind, job):
        if kind == "failed":
            warn(args, f"{job.operator}, {job.unit}, α = {job.alpha:g}: job failed (see study.html)")

    where = args.scheduler or f"a local cluster of {args.workers} worker processes"
    print(f"study {manifest.name}: {len(manifest.operators)} operators × {len(manifest.units)} arm(s) × "
          f"{len(manifest.alphas)} α on {where}", flush=True)
    try:
        run = study.run_study(manifest, args.out, scheduler=args.scheduler, workers=args.workers,
                              progress=progress, on_event=on_event, on_start=lambda link: print(
                                  f"Dask dashboard: {link}", flush=True))
    finally:
        bar.close()
    print(f"ran {run.ran} jobs, skipped {run.skipped} finished before, {run.failed} failed, in {run.seconds:.1f} s")
    print(f"wrote {run.paths['parquet']}, {run.paths['html']}")


def cmd_serve(args) -> None:
    if not _is_loopback(args.host):
        print(f"baseplace serve: warning: listening on {args.host}:{args.port}, beyond this machine. The dashboard "
              "has no authentication: anyone who can reach this port can view the recordings, upload files and "
              "start optimisations. On a shared (e.g. hospital) network, keep the default 127.0.0.1 and put an "
              "authenticating reverse proxy in front (README: \"Serving beyond this machine\").",
              file=sys.stderr, flush=True)
    frame = frame_options(args)
    if args.study is not None and args.logs:
        raise CliError("give recordings or --study, not both")
    server.main(
        args.logs,
        args.test,
        host=args.host,
        port=args.port,
        read_options=read_options(args, frame.pop("tool_point")),
        frame_options=frame,
        study_dir=args.study,
        data_dir=args.data,
        split=args.split_at_setup_change,
    )


def _is_loopback(host: str) -> bool:
    import ipaddress

    if host.lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:  # a host name: it may resolve to anything
        return False
