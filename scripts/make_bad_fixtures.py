#!/usr/bin/env python3
"""Write fixtures/bad/: malformed motion files made from real ones, each with the error mosyn must report.

Every file starts from a real take (the first frames of fixtures/bvh/cmu_02_01_first120.bvh or of
fixtures/cmu/test/walking/walking_1.txt.gz) with one defect. fixtures/bad/expected.json maps each file to a
substring of the expected message and, where the defect has one, the 1-based line it must name.

Usage: python3 scripts/make_bad_fixtures.py   (standard library only)
"""
import gzip
import io
import json
import struct
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "fixtures" / "bad"


def base_bvh(frames=4):
    text = (ROOT / "fixtures/bvh/cmu_02_01_first120.bvh").read_text()
    head, motion = text.split("MOTION\n", 1)
    lines = motion.split("\n")
    return head, lines[1], lines[2:2 + frames]  # hierarchy, "Frame Time: ..", rows


def bvh(head, rows, frames=None, frame_time="Frame Time: 0.008333"):
    n = len(rows) if frames is None else frames
    return head + "MOTION\n" + f"Frames: {n}\n" + frame_time + "\n" + "\n".join(rows) + "\n"


def line_of(text, needle, occurrence=1):
    seen = 0
    for i, l in enumerate(text.split("\n")):
        if needle in l:
            seen += 1
            if seen == occurrence:
                return i + 1
    raise ValueError(needle)


def main():
    OUT.mkdir(parents=True, exist_ok=True)
    head, ft, rows = base_bvh()
    hl = head.count("\n")  # hierarchy lines; MOTION is line hl + 1, rows start at hl + 4
    cases = {}

    def put(name, data, contains, line=None):
        p = OUT / name
        p.write_bytes(data if isinstance(data, bytes) else data.encode())
        cases[name] = {"contains": contains, "line": line}

    put("truncated_motion.bvh", bvh(head, rows, frames=10), "ends after 4 of the 10 frames", hl + 7)
    put("short_row.bvh", bvh(head, rows[:2] + [rows[2].rsplit(" ", 2)[0]] + rows[3:]), "frame 3 has 95 values", hl + 6)
    put("long_row.bvh", bvh(head, rows[:1] + [rows[1] + " 1.0"] + rows[2:]), "frame 2 has more than the 96", hl + 5)
    r = rows[1].split(" ")
    r[10] = "abc"
    put("non_numeric.bvh", bvh(head, rows[:1] + [" ".join(r)] + rows[2:]), "value 11 of frame 2: 'abc' is not a number", hl + 5)
    r = rows[0].split(" ")
    r[3] = "nan"
    put("nan_value.bvh", bvh(head, [" ".join(r)] + rows[1:]), "'nan' is not a finite number", hl + 4)
    t = bvh(head, rows).replace("OFFSET 1.363060 -1.794630 0.839290", "OFFSET 1.363060 inf 0.839290", 1)
    put("inf_offset.bvh", t, "OFFSET value 2: 'inf' is not a finite number", line_of(t, "inf"))
    t = bvh(head, rows).replace("CHANNELS 3 Zrotation Yrotation Xrotation", "CHANNELS 6 Zrotation Yrotation Xrotation", 1)
    put("channels_count_mismatch.bvh", t, "'JOINT' is not a channel (CHANNELS 6 declares 6; found 3 before it)", line_of(t, "JOINT LeftUpLeg"))
    t = bvh(head, rows).replace("CHANNELS 3 Zrotation Yrotation Xrotation", "CHANNELS 3 Zrotation Wrotation Xrotation", 1)
    put("unknown_channel.bvh", t, "'Wrotation' is not a channel", line_of(t, "Wrotation"))
    t = bvh(head, rows).replace("CHANNELS 3 Zrotation Yrotation Xrotation", "CHANNELS 3 Zrotation Zrotation Xrotation", 1)
    put("duplicate_channel.bvh", t, "channel Zrotation appears twice", line_of(t, "Zrotation Zrotation"))
    t = bvh(head, rows).replace("CHANNELS 3 Zrotation Yrotation Xrotation", "CHANNELS 7 Zrotation Yrotation Xrotation", 1)
    put("channel_count_7.bvh", t, "channel count '7' is not 0..6", line_of(t, "CHANNELS 7"))
    put("missing_frame_time.bvh", head + "MOTION\nFrames: 4\n" + "\n".join(rows) + "\n", "expected 'Frame Time:'", hl + 3)
    put("missing_frames.bvh", head + "MOTION\n" + ft + "\n" + "\n".join(rows) + "\n", "expected 'Frames:'", hl + 2)
    put("negative_frames.bvh", bvh(head, rows).replace("Frames: 4", "Frames: -3"), "Frames: '-3' is not a whole number", hl + 2)
    put("zero_frame_time.bvh", bvh(head, rows, frame_time="Frame Time: 0"), "Frame Time: '0' is not a positive number", hl + 3)
    cut = head.rsplit("}", 3)[0]
    put("missing_brace.bvh", cut, "missing '}'", cut.count("\n") + 1)
    put("no_motion.bvh", head, "no MOTION section", None)
    put("no_hierarchy.bvh", bvh(head, rows).replace("HIERARCHY\r\n", "").replace("HIERARCHY\n", ""), "expected 'HIERARCHY', found 'ROOT'", 1)
    put("empty.bvh", "", "the file is empty", 1)
    put("whitespace_only.bvh", "  \n\t\n", "the file is empty", 1)
    put("binary.bvh", b"HIERARCHY\nROOT Hips\n{\n\x00\x01\x02\x03\xff\xfe", "binary data (a NUL byte)", 4)
    put("latin1_name.bvh", bvh(head, rows).replace("ROOT Hips", "ROOT H\u00fcfte").encode("latin-1"), "binary data (invalid UTF-8)", 2)
    t = bvh(head, rows).replace("\tOFFSET 0.000000 0.000000 0.000000\n\tCHANNELS 6", "\tCHANNELS 6", 1)
    put("missing_offset.bvh", t, "Hips has no OFFSET", None)
    put("extra_rows.bvh", bvh(head, rows + rows[:1], frames=4), "more frame rows than the 4 declared", hl + 8)
    put("unknown_keyword.bvh", bvh(head, rows).replace("JOINT LeftUpLeg", "JIONT LeftUpLeg", 1),
        "expected OFFSET, CHANNELS, JOINT, End Site or '}', found 'JIONT'", line_of(bvh(head, rows), "JOINT LeftUpLeg"))

    with gzip.open(ROOT / "fixtures/cmu/test/walking/walking_1.txt.gz", "rt") as f:
        ex = [l.rstrip("\n") for l in f][:5]
    put("expmap_short_row.txt", "\n".join(ex[:2] + [ex[2].rsplit(",", 1)[0]] + ex[3:]) + "\n", "row 3 has 116 values, row 1 has 117", 3)
    r = ex[1].split(",")
    r[40] = "0.1x"
    put("expmap_text_value.txt", "\n".join(ex[:1] + [",".join(r)] + ex[2:]) + "\n", "value 41 of row 2: '0.1x' is not a number", 2)
    r = ex[3].split(",")
    r[5] = "NaN"
    put("expmap_nan.txt", "\n".join(ex[:3] + [",".join(r)] + ex[4:]) + "\n", "value 6 of row 4: 'NaN' is not a finite number", 4)
    put("expmap_bad_width.txt", "1,2,3,4\n5,6,7,8\n", "row 1 has 4 values", 1)
    r = ex[2].split(",")
    r[7] = ""
    put("expmap_empty_field.txt", "\n".join(ex[:2] + [",".join(r)] + ex[3:]) + "\n", "value 8 of row 3: an empty field", 3)
    buf = io.BytesIO()
    with gzip.GzipFile(filename="", mode="wb", fileobj=buf, mtime=0) as g:
        g.write(("\n".join(ex) + "\n").encode() * 20)
    put("expmap_truncated.txt.gz", buf.getvalue()[: len(buf.getvalue()) // 2], "gzip stream is damaged", None)
    put("expmap_empty.txt", "\n\n", "the file is empty", 1)
    put("not_really.npy", b"\x93NUMPY garbage", "not a float64/float32 .npy array", None)
    hdr = "{'descr': '<f8', 'fortran_order': False, 'shape': (2, 2, 2), }"
    hdr += " " * (118 - len(hdr)) + "\n"
    put("three_d.npy", b"\x93NUMPY\x01\x00" + struct.pack("<H", len(hdr)) + hdr.encode() + struct.pack("<8d", *range(8)),
        "expected a 2-d array (frames x dims), found shape [2, 2, 2]", None)
    put("unknown_extension.mot", "1 2 3\n", "unknown file type", None)

    (OUT / "expected.json").write_text(json.dumps(cases, indent=1, sort_keys=True) + "\n")
    (OUT / "README.md").write_text(
        "# Malformed inputs\n\nEach file is a real take (CMU walk, BVH or expmap rows) with one defect; `expected.json` "
        "gives the message mosyn must print (a substring) and the line it must name. Rebuild with "
        "`python3 scripts/make_bad_fixtures.py`. Attribution of the source takes: see `../bvh/README.md` and "
        "`../cmu/README.md`.\n")
    print(f"fixtures/bad: {len(cases)} files")


if __name__ == "__main__":
    main()
