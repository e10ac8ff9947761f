#!/usr/bin/env python
"""What an upload that never completes costs the server (issue 24, item 4).

Starts ``designer.testing.DesignerHarness`` in this process with one page,
which announces an upload of ``--announce`` MiB (default 1024) on the Open
file button and sends ``--send`` MiB of it (default 256) in viser's 512 KiB
parts, without ever finishing; then a second upload the same way. Prints
the process's resident memory (VmRSS) before and after, what viser holds of
the unfinished uploads, and what the page was told. Before the bounds, the
server kept every part (about 1 MiB per MiB sent); after, an announcement
beyond the file limit is refused at its first message.

Usage: python bench/bench_upload_rss.py [--announce 1024] [--send 256]
"""

from __future__ import annotations

import argparse
import time
import uuid

from designer.testing import DesignerHarness

PART = 512 * 1024


def rss_mib() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--announce", type=int, default=1024, help="MiB each upload announces")
    ap.add_argument("--send", type=int, default=256, help="MiB of each upload actually sent")
    a = ap.parse_args()
    with DesignerHarness(timeout=120) as h:
        page = h.page()
        c = page.client
        button = c.gui_by_label("Open file (design or AIM JSON)", type="upload_button")
        before = rss_mib()
        chunk = b"x" * PART
        t0 = time.monotonic()
        for k in range(2):
            t = str(uuid.uuid4())
            size = a.announce * 1024 * 1024
            c.send_message({"type": "FileTransferStartUpload", "source_component_uuid": button.uuid,
                            "transfer_uuid": t, "filename": f"never{k}.json", "mime_type": "application/json",
                            "size_bytes": size, "part_count": size // PART})
            for i in range(a.send * 1024 * 1024 // PART):
                c.send_message({"type": "FileTransferPart", "source_component_uuid": button.uuid,
                                "transfer_uuid": t, "part_index": i, "content": chunk})
        time.sleep(2.0)
        h.settle(page)
        guis = [h.app.server.gui, *(cl.gui for cl in h.app.server.get_clients().values())]
        held = sum(len(p) for g in guis for s in g._current_file_upload_states.values() for p in s["parts"].values())
        after = rss_mib()
        told = [n.body for n in c.all_notifications if n.title in ("Refused", "Warning")]
        print(f"sent 2 x {a.send} MiB of 2 x {a.announce} MiB announced in {time.monotonic() - t0:.1f} s")
        print(f"RSS {before:.0f} -> {after:.0f} MiB (+{after - before:.0f}); viser holds {held / 2**20:.1f} MiB "
              f"of unfinished uploads")
        print("the page was told:", told[-1][:160] if told else "nothing")


if __name__ == "__main__":
    main()
