"""``designer serve``: the web designer."""

from __future__ import annotations

from ._common import _positive_int, resolve_file, scheduler_address


def cmd_serve(a) -> int:
    from ..app import serve

    return serve(host=a.host, port=a.port, design_file=str(resolve_file(a.design)) if a.design else None, autosave=a.autosave, catalog_file=a.catalog,
                 examples_dir=a.examples, token=a.token, allow_origins=a.allow_origin,
                 explore_workers=a.explore_workers, scheduler=a.scheduler, token_file=a.token_file,
                 no_token=a.no_token)


def register(add) -> None:
    sp = add("serve", cmd_serve, "start the web designer", file=False)
    sp.add_argument("--host", default="127.0.0.1",
                    help="address to listen on (default 127.0.0.1, this machine only; 0.0.0.0 for every address, "
                         "which requires an access token)")
    sp.add_argument("--port", type=int, default=8080, help="port (default 8080; 0 for any free port)")
    sp.add_argument("--token", help="access token the page must present, at least 8 characters (default: "
                                    "$MODULAR_DESIGNER_TOKEN, else a random one, printed in the address at start). "
                                    "Other users of this machine see this option in ps: prefer "
                                    "$MODULAR_DESIGNER_TOKEN or --token-file")
    sp.add_argument("--token-file", metavar="FILE", help="read the access token from the first line of FILE "
                                                         "(not visible in ps, unlike --token)")
    sp.add_argument("--no-token", action="store_true",
                    help="require no access token: any user or process of this machine can then open and edit "
                         "the design. Only with --host 127.0.0.1, on a single-user machine")
    sp.add_argument("--allow-origin", action="append", default=[], metavar="ORIGIN",
                    help="also accept pages from this origin, e.g. https://designer.example.com behind a reverse "
                         "proxy (repeatable)")
    sp.add_argument("--design", metavar="FILE", help="open this design instead of the embedded default")
    sp.add_argument("--autosave", metavar="PATH", help="autosave file (default: ~/.local/state/modular-designer/autosave.json)")
    sp.add_argument("--examples", metavar="DIR", help="folder of example designs to offer (its tasks/ folder: "
                                                     "the Explore tab's tasks)")
    sp.add_argument("--explore-workers", type=_positive_int, metavar="N",
                    help="worker processes of the Explore tab's searches (default: one less than the CPUs this process "
                         "may use, at least 1; in a container, its --cpus / --cpuset-cpus)")
    sp.add_argument("--scheduler", metavar="ADDRESS", type=scheduler_address,
                    help="run the Explore tab's searches on this Dask scheduler (tcp://host:8786) instead")
