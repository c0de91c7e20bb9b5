"""The held-out check of the abstention limits: its replay of the readers' chain."""

import json
from dataclasses import asdict, replace

import numpy as np
import pytest

from layercode import bench_calibration as cal
from layercode.atomic import write_text
from layercode.bench_decode import DATA, truth_of
from layercode.errors import LayerCodeError

TRUTH = "101100010000010111111110"
WRONG = "101110100100000101111111"


def vote(**fields) -> cal.Vote:
    base = dict(name="x.png", truth=TRUTH, scan_found=False, untagged=False, scan_bits=TRUTH, scan_sites=6,
                scan_exact=4, scan_agreement=0.9, scan_margin=0.5, scan_share=1.0, graph_found=False,
                graph_bits=None, graph_exact=0, graph_agreement=0.0, graph_margin=-1.0, graph_orientation=0.0,
                graph_share=0.0, graph_exact_of_scan=0, closer_found=False, closer_bits=None, closer_sites=0,
                closer_exact=0, closer_agreement=0.0, closer_margin=-1.0, closer_share=0.0, graph_closer_found=False,
                graph_closer_bits=None, graph_closer_exact=0, graph_closer_agreement=0.0, graph_closer_margin=-1.0,
                graph_closer_orientation=0.0, graph_closer_share=0.0)
    return cal.Vote(**{**base, **fields})


def test_the_chain_falls_through_profile_reader_graph_and_agreement():
    now = cal.current_limits()
    graph_read = dict(graph_bits=WRONG, graph_exact=9, graph_agreement=0.9, graph_margin=0.6,
                      graph_orientation=1.0, graph_share=1.0)
    graph_vote = dict(graph_bits=WRONG, graph_exact=2, graph_agreement=0.9, graph_margin=0.1,
                      graph_orientation=1.0, graph_share=1.0)  # refused on its margin
    graph_again = dict(graph_closer_found=True, graph_closer_bits=WRONG, graph_closer_exact=6,
                       graph_closer_agreement=0.9, graph_closer_margin=0.5, graph_closer_orientation=1.0,
                       graph_closer_share=1.0)
    closer_read = dict(closer_found=True, closer_bits=WRONG, closer_sites=6, closer_exact=5, closer_agreement=0.9,
                       closer_margin=0.5, closer_share=1.0)
    votes = [vote(),                                               # the profile reader accepts
             vote(scan_exact=1, **graph_read),                     # it refuses, the graph reads (wrong)
             vote(scan_exact=1, untagged=True, **graph_read),      # no tag in view: the graph is not asked
             vote(scan_exact=1, graph_bits=TRUTH, graph_exact=1),  # both refuse, but read the same bits
             vote(scan_exact=1, scan_margin=0.1, graph_bits=TRUTH),  # ... with the weakest bit too weak
             vote(scan_exact=1, graph_exact_of_scan=2),            # the graph read its vote at two starts
             vote(scan_exact=1, **closer_read),                    # all refuse; the closer look reads
             vote(scan_exact=1, untagged=True, **closer_read),     # (no tag in view: no closer look)
             vote(scan_exact=1, scan_margin=0.25, graph_bits=TRUTH, **closer_read),  # agreeing comes first
             vote(scan_exact=1, **graph_read, **closer_read),      # the graph reads first
             vote(scan_exact=1, **graph_vote, **graph_again),      # all refuse; the graph reads its vote closer
             vote(scan_exact=1, **{**graph_vote, "graph_exact": 1}, **graph_again),  # too few starts to look
             vote(scan_exact=1, **graph_vote, **{**graph_again, "graph_closer_bits": TRUTH}),  # other bits
             vote(scan_exact=1, **graph_vote, **graph_again, **closer_read)]  # the profile reader's look first
    assert cal.answers(votes, now) == [TRUTH, WRONG, None, TRUTH, None, TRUTH, WRONG, None, TRUTH, WRONG,
                                       WRONG, None, None, WRONG]
    assert cal.replay(cal.vote_arrays(votes), *cal._accepted(cal.vote_arrays(votes), now))[3].tolist() == \
        [False] * 10 + [True, False, False, False]
    looser = replace(now, scan_exact=1)
    assert cal.answers(votes, looser)[:3] == [TRUTH, TRUTH, TRUTH]
    stricter = replace(now, scan_exact=6)  # the closer look is held to the same limits
    assert cal.answers(votes, stricter)[6] is None


def test_outcomes_count_right_and_wrong_per_limit():
    votes = [vote(scan_exact=e, scan_bits=TRUTH if e > 2 else WRONG) for e in range(1, 6)]
    grid = [replace(cal.current_limits(), scan_exact=e) for e in (1, 3, 6)]
    right, wrong = cal.outcomes(votes, grid)
    assert right.sum(1).tolist() == [3, 3, 0] and wrong.sum(1).tolist() == [2, 0, 0]


def test_best_limits_keeps_to_the_budget_and_else_misreads_least():
    right = np.array([[1, 1, 1, 0], [1, 1, 0, 0], [1, 0, 0, 0]], bool)  # 3, 2, 1 right
    wrong = np.array([[0, 0, 0, 1], [0, 0, 1, 1], [0, 1, 0, 0]], bool)  # 1, 2, 1 wrong
    assert cal.best_limits(right, wrong, budget=0.25) == 0
    assert cal.best_limits(right[1:], wrong[1:], budget=0.25) == 1  # limits 1 misread too much
    assert cal.best_limits(right[:2], wrong[:2], budget=0.0) == 0  # none within: the fewest misreads
    runs = cal.held_out(np.tile(right, 50), np.tile(wrong, 50), splits=3, budget=0.5)  # limits 0 read most on any half
    assert len(runs) == 3 and all(r["fit_images"] + r["images"] == 200 for r in runs)
    assert all(r["chosen"] == 0 for r in runs)


def test_saved_votes_load_back_and_a_wrong_file_says_so(tmp_path):
    votes = [vote(), vote(name="y.png", scan_bits=None)]
    path = tmp_path / "votes.jsonl"
    assert cal.main(["--load", str(tmp_path / "absent.jsonl")]) == 2
    write_text(path, "".join(json.dumps(asdict(v)) + "\n" for v in votes))
    assert cal.load_votes(path) == votes
    (tmp_path / "bad.jsonl").write_text('{"name": 1}\n')
    with pytest.raises(LayerCodeError, match="no votes saved by --save of this version.*record them again"):
        cal.load_votes(tmp_path / "bad.jsonl")


def test_the_replay_matches_the_readers_on_the_authors_images():
    """The copied accept rules decide as the readers do, and the chain answers as read_tag."""
    names = ["renders/successful/10104559_00.png", "renders/successful/10097866_07.png",
             "renders/successful/10061258_03.png", "jpeg/10052562_12.jpg", "jpeg/10055660_03.jpg"]
    files = [DATA / n for n in names]
    if not all(f.exists() for f in files):
        pytest.skip(f"the authors' images are absent ({DATA})")
    from layercode.decode import read_photo
    from layercode.decode.readers import read_tag

    photos = [read_photo(f) for f in files]
    votes = [cal.read_votes(p, f.name, format(truth_of(f), "024b")) for p, f in zip(photos, files)]
    assert cal.replay_differences(votes, cal.current_limits()) == []
    told = [read_tag(p, bits=24, check="none") for p in photos]
    assert cal.answers(votes, cal.current_limits()) == [r.bits if r.found else None for r in told]
    assert {v.scan_found for v in votes} == {True, False}  # both ways through the chain
