"""`ir2`: the learned IR2 policy as a planner (greedy at inference, sampled in training).

Each decision: keep the hierarchical graph current (the same `GraphPlanner` upkeep and graph
swapping as the baselines), build the IR2 observation, let the attention network pick one of the
K action slots (the current node and its graph neighbours), and drive toward that node with the
same hop-limited, collision-checked motion as every baseline (`max_hop_spacings`), so comparisons
are fair. It decides every step: a robot stopped part-way along a long edge sees its nearest node
as "current" and usually picks the node it was heading for.

Like the baselines it grows the graph toward the frontier when no node it can reach sees any
(`bridge_to_frontier`), so a policy is never left without a useful action. (Until session 11 it
bridged only when no node at all saw frontier: a robot whose merged map held frontier nodes in a
part of its graph not linked to its own shuttled between two nodes to the end of the episode.)
And like them it hands its map over at the end of the mission (`handover`): a robot with nothing
left to explore goes to meet a teammate out of contact whose map is behind; the network decides
every step the rule does not. Rules and network share one action set: a rule closes slots
(`closed_slots`), so training rollouts, SAC and inference all see what the robot may do.

`prepare` / `act` split a decision so a training rollout can batch the network over all robots
(and a teacher can label the same observation).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import torch

from ir2swarm.allocation import allocated_viewpoint
from ir2swarm.belief import FREE
from ir2swarm.graph import CombinedGraph, segments_clear
from ir2swarm.observation import FEATURES, Observation, ObservationParams, nearest_sq_distance
from ir2swarm.planners.base import Decision, RobotView, check_params
from ir2swarm.planners.common import MOTION_DEFAULTS, GraphPlanner, search_post, search_posts
from ir2swarm.planners.pursuit import frontier_clusters, nearest_chain, reachable_nearest
from ir2swarm.policy import GraphInput, collate, from_observation, load_model
from ir2swarm.policy.batch import INPUT_FEATURES

DEFAULTS = {
    **MOTION_DEFAULTS,
    "checkpoint": "",  # model file; "" = $IR2SWARM_MODEL or models/ir2.pt
    "map_surplus": "model",  # "model": as the model was trained (its meta); "on" / "off" (the ablation)
    "sample": False,  # sample the action (training) instead of taking the most likely one
    "temperature": 1.0,  # of the sampled softmax (logits / temperature), with `sample`
    # Whether the robot may stay on its node while a node of its graph still has utility. The
    # paper's action set always holds the current node (True); but nothing changes for a lone
    # robot that stays, so a greedy policy that stays once stays for good (seen on hybrid maps:
    # a robot parked from step 140 to the end with 28 utility nodes in its graph), and its
    # teachers never stay with utility left. False: slot 0 is masked then, at every decision and
    # in training rollouts (first 30 hybrid maps, shipped session-8 model: S 93.3 -> 96.7 %).
    "stay_with_utility": False,
    # Whether a robot with no utility left in its graph may stay while a teammate it knows of is
    # owed map (the map-surplus feature > 0 somewhere: its map is behind by >= dM_min). Finished
    # robots of the session-11 model stood still while one teammate explored what they knew: most
    # of its failures (models/HISTORY.md, "Session 11"). False closes the stay then and leaves the
    # move to the policy (the surplus feature marks the way). Inert without the surplus feature.
    # Shipped model, 100 maps of eval seed 0 (S % / D): hybrid True 99 / 1225, False 97 / 1243;
    # corridor True 93 / 3299, False 96 / 3312: the moves it forces rarely reach the teammate in
    # time (the policy never learnt this state), so the stay stays open by default.
    "stay_when_owed": True,
    # Whether the robot may drive straight back to where it decided last while its map has not
    # changed since. A greedy memoryless policy that picks B at A and A at B shuttles between the
    # two as long as nothing it sees changes (session 11: a hybrid robot pacing between two cells
    # 15 apart for the last 73 steps of an episode). "open": always (the paper's action set);
    # "once": the first return is free, a second round trip is closed (the way back to B stays
    # shut at A); "closed": every return while the map is unchanged. New map opens it again; the
    # other slots stay open. First 30 maps of eval seed 0, stage-2n model at 50 min (S % / D):
    # hybrid open 96.7 / 1176, once 100 / 1111, closed 100 / 1120; corridor open 100 / 3362, once
    # 100 / 3294 (the session-8 model, trained before it, lost on hybrid with "closed").
    "backtrack": "once",
    # End-of-mission handover, a rule like the baselines' (pursuit: "a robot with nothing to explore
    # pursues the nearest teammate whose map is behind its own"): a robot whose graph has no
    # utility left goes to meet the nearest teammate out of contact whose map is behind its own by
    # at least dM_min, along that teammate's predicted way (where it was heard, the goal it shared,
    # then the frontier it shared, nearest first), at the first point it can reach before the
    # teammate, and waits there (`meeting_point`); of linked robots only the lowest id goes for a
    # given teammate, the others stay where it may come back. The policy decides every other step.
    # The learnt policy mostly stays in this state (its teacher's labels there are mostly "stay":
    # 68 of 108 in ten DAgger episodes), so a finished team stood while one robot re-explored what
    # they knew: hybrid eval map 5 (seed 0), union of the maps complete at step 44, episode 121
    # steps (pursuit 58; 86 with the rule). Chosen on eval seed 1 (30 maps each, shipped model, S %
    # / D): off: hybrid 96.7 / 1340, corridor 93.3 / 3300; every finished robot chasing: 100 / 1334,
    # 96.7 / 3303, but on complex map 2 (seed 0) four robots chased a 110-step-old record for 221
    # steps and the episode failed (198 steps without the rule); one chaser: 100 / 1332, 93.3 / 3296
    # (complex map 2: success in 216 steps).
    "handover": True,
    # Whether a handover meeting point our graph does not come near (a teammate's part of the
    # map, merged without its graph) gets a bridge grown to it (`bridge_to`); without, the robot
    # "waited" at its node nearest the point, up to 200 cells away (hybrid map 7 of eval seed 2:
    # a finished robot waited there for the last 30 steps of a 186-step episode).
    "handover_bridge": True,
    # Steps a handover waits at a meeting point the teammate was due at already (stale news: it
    # has most likely passed). Waiting HANDOVER_WAIT there as when early (10, until session 15)
    # made a finished robot walk a 90-step-old record's way at 10 idle steps per point, and the
    # episode ran out (hybrid map 64 of eval seed 2). Eval seed 1, 30 maps, shipped soup (S % / D):
    # 10: hybrid 100 / 1221, corridor 96.7 / 3321; 0: 100 / 1216, 96.7 / 3315 (two maps changed
    # on each). Tried and dropped: cycling the way again once every point was tried (no change),
    # heading for the way's far end when the teammate is past every point (corridor 93.3 / 3349).
    "handover_late_wait": 0,
    # Search posts for a teammate whose news is older than this many steps (0 = off). Its way,
    # predicted from stale news, is mostly wrong (the lone robot re-explores what the team holds,
    # unpredictably), and finished robots out of contact with each other all plan on the same
    # record, so they searched the same wrong part of the map (hybrid map 32 of eval seed 2: three
    # of them in the south-east for 60 steps while the lone one explored the north-west). Instead
    # the known free space is cut into n - 1 regions (`search_posts`: the same on every finished
    # robot's complete map), and each robot but k waits at the centre of its own one, by id,
    # for `handover_post_wait` steps (the lone robot, exploring, comes within range of one), then
    # walks k's way as before (a lone robot stuck pacing with frontier left never comes: hybrid
    # map 8 of eval seed 0, found at step 118 by a robot walking its way, never from the posts).
    # On since session 30. Against 0, shipped 2w, 100 maps per eval seed (S % / D, paired dD):
    # hybrid seeds 0, 2-5 99.4 / 1179.5 against 99.2 / 1190.7, -11.2 +- 4.0; held-out seeds 6, 7
    # -7.3 +- 7.7 and -1.5 +- 6.6 (S 100 / 99 against 100 / 100); corridor seeds 0, 2-5 97.0 / 3302
    # against 96.6 / 3301, +0.6 +- 2.6; complex seeds 0, 3 (30 maps each) 100 / 5040 against
    # 96.7 / 5192. Age 40 failed hybrid map 8 of seed 0; a 60-step wait was no better on the
    # tail of long splits.
    "handover_post_age": 60,
    "handover_post_wait": 30,
    # Which free cells the posts cut: "map", all of the (complete) map; "unseen", those the lost
    # teammate had not seen when it was last linked to this robot (`GraphPlanner.post_free`): it
    # must still explore them. Session 32: in hybrid episodes with a robot alone for 100+ steps,
    # the union of the maps was complete 75 steps (mean) before the lone robot was found. Against
    # "map", 800 hybrid maps (seeds 0, 2-8): unseen -2.0 +- 1.6 cells, with age 30 -4.8 +- 2.7,
    # both one failure more (795 against 796); corridor seeds 0, 2-4: unseen -0.4 +- 1.6. A lone
    # robot long away has explored much of its unseen region already (posts there then bunch).
    # "ahead" (session 36): of the unseen cells, those farther (geodesic) from where it was last
    # heard of than what it has swept since at this robot's own lone pace: where it comes last.
    # Against "map" (seeds 0, 2, 200 maps each): hybrid -2.9 +- 4.4 cells, corridor -3.5 +- 2.7,
    # same successes; it changes 12 and 8 episodes, so the gain is bounded by how rarely posts act.
    "handover_post_region": "map",
    # Where in its region a post stands: 0, the region's centre (k-means, `search_posts`); R > 0,
    # the n - 1 cells that together overlook the most free space within R cells in line of sight
    # (`coverage_posts`): walls stop the signal, so a post in a room sees the room only, and one at
    # a junction sees the corridors a lone robot must drive. Session 33, R = 100 against 0: 800
    # hybrid maps (seeds 0, 2-8) -0.2 +- 1.2 cells, with a 60-step wait -0.9 +- 1.3 (798 against
    # 796 successes); corridor seeds 0, 2-4 with the 60-step wait -1.1 +- 3.1. The posts see half
    # as much again of the map and the lone robot is found no sooner, so it stays off.
    "handover_post_cover": 0.0,
    # Commit when stuck (0 = off): a robot whose map grew by less than `commit_gain` of the map
    # area over its last `commit_after` decisions while its graph still has utility drives to the
    # nearest node with utility (by path) that it has not stood on (session 30; before, any)
    # instead of the network's choice, until its map grows again. A greedy memoryless policy can
    # dither between far frontiers in opposite directions (hybrid map 84 of eval seed 2: a lone
    # robot paced in a 100-cell patch from step 24 to 169 with 500 frontier cells in its map;
    # `backtrack` only stops two-node shuttles; most of its frontier was seen through a corner it
    # cannot pass, so the nodes it stood on kept their utility). At 15 it rescued such robots but
    # cut into ordinary drives through explored ground: hybrid seeds 1 / 2 (100 maps each)
    # +61.9 +- 24.7 / +28.4 +- 18.2 cells against off, S 97 / 99 % (off: 99 / 100). At 40 (on since
    # session 34) it waits out those drives and still catches the robots that pace for 100+ steps
    # with frontier left, alone or as a linked pair: 3 of 4 traced hybrid failures (seed 10 map 40: a
    # pair at 61 % of the map from step 60 to 196, heading by turns for frontier 340 cells east and
    # west). It finishes 5 of the 8 failed hybrid episodes of seeds 0, 2-10; over those 1000 maps
    # 99.7 % against 99.2 %, -6.4 +- 2.1 cells (58 episodes changed; models/HISTORY.md, "Session
    # 34"); corridor seeds 0, 2, 3: no episode changes (corridor maps keep growing); complex seeds
    # 0, 3, 6, 9 (120 maps): -73.7 +- 41.4, S 99.2 against 97.5 %. At 30 (session 35): 1000 hybrid
    # maps -0.6 +- 2.1 against 40 (137 episodes changed), level, so 40 stays.
    "commit_after": 40,
    "commit_gain": 0.002,
    # Come back when long alone (0 = off): a robot without any link for this many decisions,
    # with utility left, drives to the nearest (by path) of the search posts its own map gives
    # (`search_posts` over its free cells, the cut its finished teammates make of theirs when its
    # news goes stale), waits there `return_wait` steps, then explores on; again after as many
    # more decisions alone. Session 32: in the hybrid splits of 100+ steps the others were all
    # done at a median of step 110 and the split ended at 149, while the lone robot re-explored
    # what they held. Session 34, against off, 1000 hybrid maps (seeds 0, 2-10): 100 decisions,
    # -0.8 +- 1.3 cells (S 99.0 against 99.2 %); to the contact point, -1.0 +- 1.7 (99.2 %); posts
    # within 150 cells only, -1.1 +- 1.2 (99.0 %); 80 decisions (seed 0) +3.3 +- 6.2. About half
    # of those splits have the others still exploring at 100 decisions, and the trips that meet
    # finished teammates save little more than the ones that do not cost, so it stays off.
    "return_after": 0,
    "return_wait": 10,
    # Where a `return_after` trip goes: "posts", the nearest search post; "contact", where this
    # robot stood at its last link (its teammates' record of it holds that point: the first point
    # of the way a finished teammate walks for it, `meeting_point`). And how far at most (path
    # cells, 0 = any): a farther trip is not taken.
    "return_to": "posts",
    "return_reach": 0.0,
    # With R > 0 a `return_after` trip starts only once every node with utility lies within R
    # cells of a frontier point a teammate shared when last heard (`shared_frontier`): all that is
    # left to this robot is what the team knew to explore when they parted, so the team has most
    # likely explored it since, and coming back is worth more than going there.
    "return_old_radius": 0.0,
    # With `commit_after`, commit only after this many steps without a link to any teammate (0 =
    # linked or not): a lone robot that dithers explores slowly what its team may be waiting for,
    # while a linked robot's long drive is usually toward the part its team left it. Session 30,
    # with posts, commit_after 15: on the 33 hybrid episodes (seeds 0, 2-5) with a robot alone for
    # 100+ steps, 40 shortened them by 75 +- 46 cells, but over all 500 maps it was +0.7 +- 4.2
    # (99.4 % either way, 77 episodes changed), so the pair stays off.
    "commit_alone": 0,
    # Spreading out (session 17): a robot within `spread_near` cells of a linked teammate with a
    # lower id lowers each slot's logit by spread * max(0, 1 - d / spread_radius), d the slot
    # node's distance to that teammate. Linked robots see one merged graph and the network,
    # trained on what it could read, followed the robot ahead (herding: 11 % of robot-steps on
    # hybrid maps against pursuit's 6 %): its goal features, cells within claim_radius of the
    # teammate's heading, mark every slot of a robot one node behind (flat, so no slot reads as
    # claimed), while its teacher's labels there avoid the lower id's claimed cluster (agreement
    # 0.28-0.37 in those states against 0.46-0.55 elsewhere). 0 = off. Chosen on eval seed 1 (30
    # maps, shipped soup, S % / D): off: hybrid 100 / 1216, corridor 100 / 3261; 1: 100 / 1198,
    # 100 / 3239; 3: hybrid 100 / 1212. Then, 100 maps each, off -> 1: seed 0 hybrid 1231 -> 1186,
    # corridor 97 / 3319 -> 95 / 3333; seed 3 hybrid 1220 -> 1178, corridor 92 / 3303 -> 97 / 3307;
    # but seed 2 hybrid 1149 -> 1187 and complex (seed 0, 30 maps) 100 / 5170 -> 96.7 / 5354.
    "spread": 1.0,
    "spread_radius": 30.0,
    "spread_near": 15.0,
    # How `spread` scores a slot: "near", by its node's distance to the teammate (above);
    # "heading", by how far the move points the way the teammate heads: spread * max(0, cos),
    # cos between the move and the way from here to the teammate's shared heading (its position
    # when it shared none). "near" pushes hardest toward the slots farthest off the teammate,
    # which are the longest moves. Session 39, corridor seeds 0 and 2, spread 3 / near 30:
    # heading +150.4 +- 35.9 cells against the default at the same 98 % (more steps, too).
    "spread_mode": "near",
    # Unpacking (0 = off): a robot within `spread_near` cells of a linked lower-id teammate drives
    # for up to this many decisions to the viewpoint the team's greedy allocation gives it
    # (`allocated_viewpoint`, pursuit's allocation from this robot's graph and the poses and
    # headings its linked teammates share), until it stands there or the viewpoint has no utility
    # left. Linked robots on one node see one merged graph and nearly the same inputs, so a
    # greedy policy sends them the same way, and `spread` only tilts logits by up to 1: corridor
    # map 73 of eval seed 2 (session 35), all four robots on one cell from step 136 to the end
    # (74 % -> 98.4 %, failed); pursuit's allocation gives linked robots different clusters.
    # `unpack_after`: only once it has stood next to one for this many decisions in a row (a
    # pass-by or the start block, which `spread` already breaks up, is no pack). Against off
    # (session 35, paired): 30: corridor seeds 0, 2 +13.2 +- 35.9 cells, S 96.5 against 98.0 %
    # (connected 0.34 -> 0.30), hybrid seeds 0, 2 -3.4 +- 24.0, S 99.5 against 100 %; after 10:
    # corridor seed 0 +12.2 +- 29.3, hybrid seed 0 +10.9 +- 25.2. Packs in a maze are mostly a
    # team with one front left (all utility up one passage), which no allocation splits.
    "unpack": 0,
    "unpack_after": 1,
    # Opening (0 = off): for the first this many steps of the episode every robot drives to the
    # viewpoint the team's greedy allocation gives it (as `unpack` does, from the start block).
    # Session 39: the corridor splits that leave a robot alone for 150+ steps begin at steps 4-12,
    # mostly with one robot leaving the whole team of four (3 + 1), where pursuit's allocation
    # first splits the team in pairs. Session 40, 12 against off: corridor (seeds 0, 2-4, 11-18,
    # 1200 maps) -15.5 +- 14.3 cells at 97.4 % against 97.0 %, long splits 74 against 103; but
    # hybrid (seeds 0, 2-4) +21.1 +- 15.5 at 99.8 % against 100 %, runs alone >= 100 25 against 19.
    "opening": 0,
    # Tether (0 = off): for the first this many steps, a robot that sees a linked teammate (within
    # `tether_radius` cells, the straight line between them through cells its map knows free) may
    # not take a slot whose node would see none. A split in pairs stays open, a robot walking off
    # from the whole team does not. The long corridor splits (session 39) mostly begin at steps
    # 4-12 with one robot leaving all three others; under the signal model a wall cuts a link
    # within a few cells, hence line of sight and not distance alone. Session 40, tether 20 within
    # 100 cells on corridor seeds 0 and 2: +1.6 +- 28.3 cells against off at 98.0 % either way, 18
    # long splits against 21. It binds only the robot that would leave; the three it would leave
    # may still walk out of its sight (a guess, not traced).
    "tether": 0,
    "tether_radius": 100.0,  # as screened; the signal model links 69-311 cells apart in the open (by X_g)
    # Late stretch (0 = off): from this step of the episode on, a move of at least half a node
    # spacing but shorter than max_hop drives on along its line to max_hop cells where that stays
    # in known free space. Session 38's `stretch` on every move cut corridor steps by 18 at +64
    # cells of D; an episode that runs long is the one that fails at the step budget, so late
    # only trades distance for pace where pace decides success. Session 39, 150 on corridor
    # seeds 0 and 2: +17.4 +- 9.6 cells, 97.5 % against 98.0 %: the failures are long splits.
    "late_stretch": 0,
}


@dataclass
class Prepared:
    graph: CombinedGraph
    obs: Observation
    inputs: GraphInput
    belief_version: int = -1  # of the belief this observation was built from
    back_slot: int = -1  # the slot leading straight back that `backtrack` closes now (-1: none)
    handover_slot: int = -1  # the slot `handover` takes now (-1: the policy decides)
    spread_penalty: np.ndarray | None = None  # [K] subtracted from the logits (`spread`), or None
    commit_slot: int = -1  # the slot `commit_after` takes now (-1: the policy decides)
    return_slot: int = -1  # the slot `return_after` takes now (-1: the policy decides)
    unpack_slot: int = -1  # the slot `unpack` takes now (-1: the policy decides)
    tether_closed: tuple = ()  # slots `tether` closes now (they would leave every teammate's sight)

    @property
    def rule_slot(self) -> int:
        """The slot a planner rule takes now, the first of handover, return, commitment and
        unpacking that does; -1: the policy decides."""
        for slot in (self.handover_slot, self.return_slot, self.commit_slot, self.unpack_slot):
            if slot >= 0:
                return slot
        return -1


class IR2Planner(GraphPlanner):
    name = "ir2"
    graph_uses_believed = True  # the graph's teammate nodes follow the same poses the observation marks

    def __init__(self, *args, policy=None, **kwargs):
        super().__init__(*args, **kwargs)
        self.knobs = check_params(self.name, self.params, DEFAULTS)
        self.obs_params = ObservationParams()
        from ir2swarm.config import ConfigError

        if self.knobs["map_surplus"] not in ("model", "on", "off"):
            raise ConfigError(f"planner.map_surplus: expected model, on or off, got {self.knobs['map_surplus']!r}")
        if self.knobs["backtrack"] not in ("open", "once", "closed"):
            raise ConfigError(f"planner.backtrack: expected open, once or closed, got {self.knobs['backtrack']!r}")
        if int(self.knobs["opening"]) < 0:
            raise ConfigError(f"planner.opening: expected a step count >= 0 (0 = off), got {self.knobs['opening']!r}")
        if int(self.knobs["tether"]) < 0 or not float(self.knobs["tether_radius"]) > 0:
            raise ConfigError(f"planner.tether: expected a step count >= 0 (0 = off) and tether_radius > 0, got "
                              f"{self.knobs['tether']!r}, {self.knobs['tether_radius']!r}")
        if int(self.knobs["late_stretch"]) < 0:
            raise ConfigError(f"planner.late_stretch: expected a step >= 0 (0 = off), got {self.knobs['late_stretch']!r}")
        if self.knobs["spread_mode"] not in ("near", "heading"):
            raise ConfigError(f"planner.spread_mode: expected near or heading, got {self.knobs['spread_mode']!r}")
        self.check_post_region("handover_post_region", self.knobs["handover_post_region"])
        self.check_post_cover("handover_post_cover", self.knobs["handover_post_cover"])
        if self.knobs["return_to"] not in ("posts", "contact"):
            raise ConfigError(f"planner.return_to: expected posts or contact, got {self.knobs['return_to']!r}")
        if not self.knobs["temperature"] > 0:
            raise ConfigError(f"planner.temperature: must be > 0, got {self.knobs['temperature']!r}")
        self._policy = policy  # injected by training; else loaded lazily from the model file
        self.model_meta: dict = {}
        self.goal: tuple[int, int] | None = None  # shared as intent["heading"]: see heading()
        # (cell, belief version) of the last two decisions, oldest first: see `backtrack`
        self._decisions: list[tuple[tuple[int, int], int]] = []
        # teammate -> {step of its record, meeting points tried since, current point, wait until}
        self._handed: dict[int, dict] = {}
        self.handover_to: int | None = None  # the teammate this robot goes to meet (shared as intent["handover"])
        self._explored: list[int] = []  # own map's free cells at each decision (`commit_after`)
        self._alone = 0  # decisions since this robot was last linked to a teammate (`commit_alone`, `return_after`)
        self._return: dict | None = None  # {"post", "until", "give_up"}: the current `return_after` trip
        self._return_due = self.knobs["return_after"]  # alone count at which the next trip starts
        self._contact: tuple[int, int] | None = None  # where this robot stood at its last link
        self._unpack: dict | None = None  # {"id": node id, "until": step}: the current `unpack` drive
        self._packed = 0  # decisions in a row next to a linked lower-id teammate (`unpack_after`)

    @property
    def policy(self):
        if self._policy is None:
            self._policy, self.model_meta = load_model(self.knobs["checkpoint"] or None)
            if torch.get_num_threads() > 1:
                torch.set_num_threads(1)  # one robot, one core: batch-1 forwards gain nothing from threads
        return self._policy

    @property
    def reads_allocated(self) -> bool:
        """Whether the model reads the `allocated` input (13-input models): the allocation is only
        worked out for those (it costs a multi-source Dijkstra per decision)."""
        from ir2swarm.policy import ModelError

        try:
            policy = self.policy
        except ModelError:
            return True  # rules only, no model file (tests of the rules): `choose` would raise it
        cfg = getattr(policy, "cfg", None)  # a stand-in policy without one: assume it reads everything
        return cfg is None or cfg.n_features > INPUT_FEATURES.index("allocated")

    @property
    def map_surplus(self) -> bool:
        if self.knobs["map_surplus"] == "model":
            self.policy  # loads the model file, and with it the meta that says how it was trained
            return bool(self.model_meta.get("map_surplus", True))
        return self.knobs["map_surplus"] == "on"

    # -- one decision in two halves ----------------------------------------------------------------
    def prepare(self, view: RobotView, source: GraphPlanner | None = None, own_goal=False) -> Prepared | None:
        """Observation of this decision. `source`: a teacher planner of the same robot that has just
        decided on this view; its graph (built the same way) is read instead of keeping a second one.
        own_goal: this robot's heading at its previous decision (default: this planner's own; a
        training env passes the one the robot broadcast, computed from the move actually made)."""
        keeper = source or self
        if source is None:
            g = self.refresh(view)
            if (len(g) and view.belief.frontier.any() and not self.utility_in_reach(g, view.position)
                    and self.bridge_to_frontier(view)):
                g = self.graph.combined
        else:
            # the teacher keeps the graph: move by it too (the hop split reads the graph's free
            # cells and the frontier), or the student would drive whole edges, unlike in eval
            self.graph, self._frontier = source.graph, source._frontier
            g = source.graph.combined
        if len(g) == 0:
            return None
        goal = self.goal if own_goal is False else own_goal
        obs = keeper.observation(view, self.obs_params, map_surplus=self.map_surplus, own_goal=goal,
                                 allocated=self.reads_allocated)
        if self.knobs["handover_post_age"] > 0 and self.knobs["handover_post_region"] != "map":
            self.note_links(view)
        self._alone = 0 if view.connected else self._alone + 1
        hand = self.handover_slot(g, obs, view)
        commit = self.commit_slot(g, obs, view)  # every decision: it keeps the windows its test reads
        back = self.return_slot(g, obs, view)
        unpack = self.unpack_slot(g, obs, view) if hand < 0 else -1
        return Prepared(g, obs, from_observation(obs), view.belief.version, self.back_slot(g, obs, view),
                        hand, self.spread_penalty(obs, view), commit if hand < 0 else -1,
                        back if hand < 0 else -1, unpack, self.tether_slots(obs, view))

    def tether_slots(self, obs: Observation, view: RobotView) -> tuple:
        """The open move slots `tether` closes now: before step `tether`, for a robot that sees a
        linked teammate, those whose node would see none (see DEFAULTS); () when none or all."""
        if view.step >= int(self.knobs["tether"]) or not view.connected:
            return ()
        mates = np.array([view.teammates[j].position[:2] for j in view.connected if j in view.teammates], np.int64)
        if not len(mates):
            return ()
        here = np.asarray(view.position[:2], np.int64)
        nodes = obs.neighbor_indices
        moves = np.flatnonzero(obs.neighbor_mask)
        moves = moves[moves > 0]
        points = np.vstack([here[None], obs.node_xy[nodes[moves]].astype(np.int64)])
        a, b = np.repeat(points, len(mates), axis=0), np.tile(mates, (len(points), 1))
        near = np.hypot(*(a - b).T) <= float(self.knobs["tether_radius"])
        seen = near.copy()
        seen[near] = segments_clear(self.graph.free, a[near], b[near])
        seen = seen.reshape(len(points), len(mates)).any(axis=1)
        if not seen[0]:
            return ()  # already out of sight: `tether` keeps links, it does not make them
        shut = moves[~seen[1:]]
        return tuple(int(s) for s in shut) if len(shut) < int(obs.neighbor_mask.sum()) else ()

    def unpack_slot(self, g: CombinedGraph, obs: Observation, view: RobotView) -> int:
        """The slot toward the viewpoint the team's allocation gives this robot while it stands
        next to a linked lower-id teammate, and on until it gets there (`unpack`), else -1."""
        hold, opening = int(self.knobs["unpack"]), view.step < int(self.knobs["opening"])
        if hold <= 0 and not opening:
            return -1
        self._packed = self._packed + 1 if hold > 0 and self.next_to_lower_id(view) else 0
        cur = int(obs.current_index)
        drive = self._unpack
        if drive is not None:
            at = np.flatnonzero(g.ids == drive["id"])
            if len(at) and at[0] != cur and g.utility[at[0]] > 0 and view.step < drive["until"]:
                slot = slot_toward(g, obs, int(at[0]))
                if slot >= 0:
                    return slot
            self._unpack = None
        if not obs.neighbor_mask[1:].any() or not (opening or hold > 0 and self._packed >= self.knobs["unpack_after"]):
            return -1
        target, _ = allocated_viewpoint(g, cur, self.believed, view.connected, self.robot_id, self.goal, view.step,
                                        self.visited_ids(), self.obs_params)
        if target < 0 or target == cur:
            return -1
        slot = slot_toward(g, obs, target)
        if slot >= 0:
            self._unpack = {"id": int(g.ids[target]), "until": max(view.step + hold, int(self.knobs["opening"]))}
        return slot

    def lower_id_headings(self, view: RobotView) -> list:
        """Where each linked lower-id teammate within `spread_near` heads: its shared heading, or
        its position when it shared none."""
        here = np.asarray(view.position[:2], float)
        out = []
        for j in view.connected:
            rec = view.teammates.get(j) if j < self.robot_id else None
            if rec is None or np.hypot(*(np.asarray(rec.position[:2], float) - here)) > float(self.knobs["spread_near"]):
                continue
            h = (rec.intent or {}).get("heading")
            out.append(h if h is not None else rec.position[:2])
        return out

    def next_to_lower_id(self, view: RobotView) -> list:
        """Positions of the linked teammates with a lower id within `spread_near` cells."""
        here = np.asarray(view.position[:2], float)
        mates = [np.asarray(view.teammates[j].position[:2], float) for j in view.connected
                 if j < self.robot_id and j in view.teammates]
        return [m for m in mates if np.hypot(*(m - here)) <= float(self.knobs["spread_near"])]

    def return_slot(self, g: CombinedGraph, obs: Observation, view: RobotView) -> int:
        """The slot toward (0: waiting at) the search post this robot comes back to after
        `return_after` decisions alone, else -1."""
        after = self.knobs["return_after"]
        if after <= 0:
            return -1
        if self._alone == 0:
            self._return, self._return_due, self._contact = None, after, tuple(int(v) for v in view.position[:2])
            return -1
        trip, cur = self._return, int(obs.current_index)
        if trip is None and (self._alone < self._return_due or not (obs.features[:, FEATURES.index("utility")] > 0).any()):
            return -1
        d_me, _ = g.dijkstra(cur)
        if trip is None:
            if self.knobs["return_old_radius"] > 0 and not self.only_old_frontier(g, self.knobs["return_old_radius"]):
                return -1
            if self.knobs["return_to"] == "contact" and self._contact is not None:
                posts = np.array([self._contact])
            else:
                posts = search_posts(view.belief.grid == FREE, max(1, view.n_robots - 1))
            lengths = [d_me[reachable_nearest(g, d_me, p)] for p in posts]
            best = int(np.argmin(lengths))
            reach = self.knobs["return_reach"]
            if reach > 0 and not lengths[best] <= reach:
                self._return_due = self._alone + after  # too far to come back: not before as many more alone
                return -1
            post = posts[best]
            trip = self._return = {"post": (int(post[0]), int(post[1])), "until": None, "give_up": self._alone + after}
        node = reachable_nearest(g, d_me, trip["post"])
        if node == cur and trip["until"] is None:
            trip["until"] = self._alone + self.knobs["return_wait"]  # there: wait
        slot = 0 if node == cur else slot_toward(g, obs, node)
        if (trip["until"] is not None and self._alone >= trip["until"]) or self._alone >= trip["give_up"] or slot < 0:
            self._return, self._return_due = None, self._alone + after  # explore on; again later
            return -1
        return slot

    def only_old_frontier(self, g: CombinedGraph, radius: float) -> bool:
        """Whether every graph node with utility lies within `radius` of a frontier point that some
        teammate shared in its last record (False when none shared any)."""
        shared = [np.asarray((r.intent or {}).get("frontier") or [], float).reshape(-1, 2) for r in self.believed.values()]
        shared = np.concatenate(shared) if shared else np.zeros((0, 2))
        util = g.xy[g.utility > 0].astype(float)
        if len(shared) == 0 or len(util) == 0:
            return False
        return bool((nearest_sq_distance(util, shared) <= radius ** 2).all())

    def commit_slot(self, g: CombinedGraph, obs: Observation, view: RobotView) -> int:
        """The slot toward the nearest node with utility that this robot has not stood on, when it
        is stuck (`commit_after`, `commit_alone`), else -1."""
        w = self.knobs["commit_after"]
        if w <= 0:
            return -1
        self._explored = [*self._explored[-w:], view.belief.free_cells]
        if self._alone < self.knobs["commit_alone"]:
            return -1
        grew = self._explored[-1] - self._explored[0]
        if len(self._explored) <= w or grew >= self.knobs["commit_gain"] * view.belief.grid.size:
            return -1
        # not a node it stood on: frontier seen there through a gap too narrow to drive or see
        # through again stays frontier however often the robot returns (pursuit discounts them too)
        util = (g.utility > 0) & ~np.isin(g.ids, self.visited_ids())
        if not util.any() or not obs.neighbor_mask[1:].any():
            return -1
        cur = int(obs.current_index)
        d_me, _ = g.dijkstra(cur)
        d = np.where(util & np.isfinite(d_me), d_me, np.inf)
        if not np.isfinite(d).any():
            return -1
        target = int(np.argmin(d))
        return -1 if target == cur else slot_toward(g, obs, target)

    def spread_penalty(self, obs: Observation, view: RobotView) -> np.ndarray | None:
        """[K] logit penalties that push this robot off a linked lower-id teammate it stands next
        to (`spread`); None when the knob is off or no such teammate is near."""
        beta = float(self.knobs["spread"])
        if beta <= 0:
            return None
        mates = self.next_to_lower_id(view)
        if not mates:
            return None
        nodes = obs.neighbor_indices
        xy = obs.node_xy[np.where(nodes >= 0, nodes, 0)].astype(float)
        if self.knobs["spread_mode"] == "heading":
            here = np.asarray(view.position[:2], float)
            move = xy - here
            ways = [np.asarray(h, float) - here for h in self.lower_id_headings(view)]
            ways = [w / n for w in ways if (n := np.hypot(*w)) > 1e-6]
            if not ways:
                return None
            length = np.maximum(np.hypot(move[:, 0], move[:, 1]), 1e-6)
            cos = np.max([(move @ w) / length for w in ways], axis=0)
            penalty = beta * np.clip(cos, 0.0, None)
            return np.where((nodes >= 0) & (length > 1e-3), penalty, 0.0)
        d = np.sqrt(nearest_sq_distance(xy, np.asarray(mates)))
        penalty = beta * np.clip(1.0 - d / float(self.knobs["spread_radius"]), 0.0, None)
        return np.where(nodes >= 0, penalty, 0.0)

    def back_slot(self, g: CombinedGraph, obs: Observation, view: RobotView) -> int:
        """The action slot whose node is where this robot made its previous decision (within half a
        node spacing), when `backtrack` closes it now: the robot has moved since, its map has not
        changed, and ("once") it stands where it decided two decisions ago. Else -1."""
        mode = self.knobs["backtrack"]
        if mode == "open" or not self._decisions:
            return -1
        here = np.array([int(view.position[0]), int(view.position[1])])
        near = 0.5 * self.graph.params.node_spacing
        (last, version) = self._decisions[-1]
        if version != view.belief.version or tuple(here) == last:
            return -1
        if mode == "once":
            if len(self._decisions) < 2:
                return -1
            before, version_before = self._decisions[0]
            if version_before != view.belief.version or np.hypot(*(here - before)) > near:
                return -1
        slots = np.flatnonzero(obs.neighbor_mask[1:]) + 1
        if len(slots) == 0:
            return -1
        gap = np.hypot(*(g.xy[obs.neighbor_indices[slots]] - last).T)
        best = int(np.argmin(gap))  # (a move cut part-way along an edge stops off the nodes)
        return int(slots[best]) if gap[best] <= near else -1

    def handover_slot(self, g: CombinedGraph, obs: Observation, view: RobotView) -> int:
        """The slot toward the teammate to hand the map to (`handover`; 0 while waiting for it),
        or -1: off, utility left in the graph, nobody owed, or nowhere left to look."""
        if not self.knobs["handover"] or not obs.neighbor_mask[1:].any():
            return -1
        if (obs.features[:, FEATURES.index("utility")] > 0).any():
            return -1
        min_delta = self.obs_params.min_delta_cells(view.belief.grid.size)
        self.handover_to = None
        owed = [k for k in sorted(self.believed) if k not in view.connected
                and view.belief.free_cells - self.believed[k].explored_cells >= min_delta
                # a linked teammate with a lower id goes for k already: stay where k may come back to
                # us (unless k's news is stale: then each robot takes its own post)
                and (self.stale(view, k) or not any((view.teammates[r].intent or {}).get("handover") == k
                                                    for r in view.connected if r < self.robot_id))]
        if not owed:
            return -1
        cur = int(obs.current_index)
        d_me, _ = g.dijkstra(cur)
        near = 0.5 * self.graph.params.node_spacing
        speed = view.distance / view.step if view.step > 0 and view.distance > 0 else 10.0  # cells per step

        best: tuple[float, int, int] | None = None  # (path length, node, k); node == cur: wait here
        for k in owed:
            rec = self.believed[k]
            s = self._handed.get(k)
            if s is None or s["step"] != rec.step:  # fresher news of k: plan afresh
                s = self._handed[k] = {"step": rec.step, "tried": [], "point": None, "until": 0}
            for _ in range(4):
                if s["point"] is None and self.stale(view, k) and not s.get("posted"):  # wait at our post
                    post = search_post(view.belief.grid == FREE, view.n_robots, self.robot_id, k,
                                       self.knobs["handover_post_cover"],
                                       self.post_free(view, k, self.knobs["handover_post_region"]))
                    trip = d_me[reachable_nearest(g, d_me, post)] / speed
                    trip = trip if np.isfinite(trip) else 0.0
                    s["point"], s["until"], s["posted"] = post, view.step + int(trip) + self.knobs["handover_post_wait"], True
                if s["point"] is None:
                    s["point"], s["until"] = meeting_point(g, rec, view.step, s["tried"], near, speed, d_me,
                                                                 self.knobs["handover_late_wait"])
                    if s["point"] is None:
                        break
                node = reachable_nearest(g, d_me, s["point"])
                if (self.knobs["handover_bridge"] and np.hypot(*(g.xy[node] - s["point"])) > 4 * near
                        and s.get("bridged") != s["point"]
                        and self.bridge_to(view, disk_mask(view.belief.grid == FREE, s["point"], near))):
                    # our graph does not come near the point (a teammate's part of the map, merged
                    # without its graph): "wait here" would wait far from it. Grow a way there; it
                    # is in the graph from the next decision (this one's observation is built)
                    s["bridged"] = s["point"]
                if node != cur:
                    break
                if view.step < s["until"]:
                    break  # there before k: wait for it
                s["tried"].append(s["point"])  # k did not come: the next point of its way
                s["point"] = None
            if s["point"] is not None and (best is None or d_me[node] < best[0]):
                best = (float(d_me[node]), node, k)
        if best is None:
            return -1
        self.handover_to = best[2]
        return 0 if best[1] == cur else slot_toward(g, obs, best[1])

    def stale(self, view: RobotView, k: int) -> bool:
        """Whether the news of teammate k is too old to predict its way (`handover_post_age`), and
        this robot's map is complete, so it may wait at a post (one with frontier it cannot reach
        keeps walking k's way, as pursuit's ambush does, so two waiting robots always meet)."""
        return (0 < self.knobs["handover_post_age"] < view.step - self.believed[k].step
                and not view.belief.frontier.any())

    def act(self, view: RobotView, prep: Prepared | None, slot: int) -> Decision:
        if prep is None:
            return Decision(None)
        node = int(prep.obs.neighbor_indices[slot])
        if node < 0:
            raise ValueError(f"slot {slot} is empty")
        self._decisions = [*self._decisions[-1:], ((int(view.position[0]), int(view.position[1])), prep.belief_version)]
        self.goal = heading(prep.graph, prep.obs, node)
        intent = {"heading": list(self.goal) if self.goal is not None else None}
        if self.knobs["handover"]:
            intent["frontier"] = shared_frontier(view)
            intent["handover"] = self.handover_to if prep.handover_slot >= 0 else None
        target = self.drive_to(view.position, self.waypoint(prep.graph, node))
        late = int(self.knobs["late_stretch"])
        if target is not None and late > 0 and view.step >= late:
            target = self.route[0] = self.stretched((int(view.position[0]), int(view.position[1])), target)
        return Decision(target, intent)

    def closed_slots(self, prep: Prepared) -> list[int]:
        """Open slots this robot may not take now: every slot but the handover's (`handover`), or
        the idle stay (`stay_with_utility`, `stay_when_owed`) and the unchanged-map way back
        (`backtrack`); never every open slot."""
        rule = prep.rule_slot
        if rule >= 0:
            return [int(s) for s in np.flatnonzero(prep.obs.neighbor_mask) if s != rule]
        closed = []
        if not self.knobs["stay_with_utility"] and stay_is_idle(prep.obs):
            closed.append(0)
        elif not self.knobs["stay_when_owed"] and stay_is_owed(prep.obs):
            closed.append(0)
        if prep.back_slot >= 0:
            closed.append(prep.back_slot)
        closed += [s for s in prep.tether_closed if s not in closed]
        n_open = int(prep.obs.neighbor_mask.sum())
        if len(closed) >= n_open:  # keep a move: the way back before an idle stay
            closed = [s for s in closed if s == 0][: n_open - 1]
        return closed

    def allowed(self, logits: torch.Tensor, prep: Prepared) -> torch.Tensor:
        """logits [K] less the `spread` penalties, with the slots this robot may not take now at
        -inf (`closed_slots`)."""
        if prep.spread_penalty is not None:
            logits = logits - torch.as_tensor(prep.spread_penalty, dtype=logits.dtype)
        closed = self.closed_slots(prep)
        if not closed:
            return logits
        shut = torch.zeros(len(logits), dtype=torch.bool)
        shut[closed] = True
        return logits.masked_fill(shut, float("-inf"))

    def action_input(self, prep: Prepared) -> GraphInput:
        """prep.inputs with the slots `allowed` closes taken out of its slot mask, so a learner (SAC)
        scores, samples and bootstraps over the action set the robot actually has."""
        closed = self.closed_slots(prep)
        if not closed:
            return prep.inputs
        mask = prep.inputs.slot_mask.copy()
        mask[closed] = False
        return dataclasses.replace(prep.inputs, slot_mask=mask)

    def choose(self, prep: Prepared) -> int:
        """The action slot: greedy, or sampled with the `sample` knob."""
        with torch.no_grad():
            logits = self.allowed(self.policy(collate([prep.inputs]))[0], prep)
        if self.knobs["sample"]:
            p = torch.softmax(logits / self.knobs["temperature"], dim=-1).numpy().astype(np.float64)
            return int(self.rng.choice(len(p), p=p / p.sum()))
        return int(torch.argmax(logits))

    def decide(self, view: RobotView) -> Decision:
        prep = self.prepare(view)
        return self.act(view, prep, self.choose(prep) if prep is not None else 0)

    def drive_to(self, position, node_xy: tuple[int, int]) -> tuple[int, int] | None:
        """One hop toward a neighbour node (the route is that single edge, cut like the baselines')."""
        here = (int(position[0]), int(position[1]))
        if here == node_xy:
            self.route = []
            return None
        self.route = [node_xy]
        self._cap_hop(here)
        return self.route[0]

    def stretched(self, here: tuple[int, int], target: tuple[int, int]) -> tuple[int, int]:
        """`target` moved on along the line from `here` to max_hop cells out, where the move is at
        least half a node spacing, shorter than max_hop, and the longer segment is known free."""
        a, b = np.asarray(here, dtype=float), np.asarray(target, dtype=float)
        length = float(np.hypot(*(b - a)))
        if not 0.5 * self.graph.params.node_spacing <= length < self.max_hop:
            return target
        end = np.floor(a + (b - a) * (self.max_hop / length) + 0.5).astype(np.int64)
        h, w = self.graph.free.shape
        if not (0 <= end[0] < w and 0 <= end[1] < h):
            return target
        if not segments_clear(self.graph.free, a.astype(np.int64)[None], end[None]).all():
            return target
        return int(end[0]), int(end[1])


def slot_toward(g: CombinedGraph, obs: Observation, target: int) -> int:
    """The open move slot whose node lies on the shortest way to graph node `target` (edge to
    the slot's node plus its path on), or -1 when none leads there."""
    d_goal, _ = g.dijkstra(target)
    slots = np.flatnonzero(obs.neighbor_mask[1:]) + 1
    nodes = obs.neighbor_indices[slots]
    cost = np.hypot(*(g.xy[nodes] - g.xy[int(obs.current_index)]).T) + d_goal[nodes]
    return int(slots[int(np.argmin(cost))]) if np.isfinite(cost).any() else -1


HANDOVER_WAIT = 10  # steps a robot waits at a meeting point past the teammate's expected arrival


def meeting_point(g: CombinedGraph, rec, now: int, tried: list, near: float, speed: float, d_me: np.ndarray,
                  late_wait: int = HANDOVER_WAIT):
    """Where to meet teammate k (its record `rec`) to hand it our map, and the step to wait there
    until (HANDOVER_WAIT past both arrivals where we are there first, `late_wait` where k was due
    already): k is predicted to walk from where it was heard, by the goal it shared, through the
    frontier it shared (nearest first; it must see all of it to finish), at our own speed. The
    first point we reach before k, else the one where we both can be soonest. (None, 0) once every
    point has been tried since this record."""
    intent = rec.intent or {}
    lead = [xy for xy in (rec.position, intent.get("heading")) if xy is not None]
    if not lead:
        return None, 0
    front = np.asarray(intent.get("frontier") or [], float).reshape(-1, 2)
    chain = [np.asarray(xy, float)[:2] for xy in lead]
    chain += [front[i] for i in nearest_chain(chain[-1], front, len(front))]
    cum = np.concatenate([[0.0], np.cumsum([np.hypot(*(b - a)) for a, b in zip(chain, chain[1:])])])
    t_k = cum / speed - (now - rec.step)  # steps from now until k is there
    t_me = np.array([d_me[reachable_nearest(g, d_me, xy)] for xy in chain]) / speed
    fresh = np.array([not any(np.hypot(*(xy - np.asarray(t))) <= near for t in tried) for xy in chain])
    ok = fresh & np.isfinite(t_me)
    if not ok.any():
        return None, 0
    early = ok & (t_me <= t_k)
    j = int(np.flatnonzero(early)[0]) if early.any() else int(np.flatnonzero(ok)[np.argmin(np.maximum(t_me, t_k)[ok])])
    # there before k: wait for it; k due there already (stale news): wait `late_wait` only
    wait = HANDOVER_WAIT if t_me[j] <= t_k[j] else late_wait
    return (int(chain[j][0]), int(chain[j][1])), now + int(np.ceil(max(t_me[j], t_k[j]))) + wait


def disk_mask(free: np.ndarray, xy, radius: float) -> np.ndarray:
    """bool mask of the free cells within `radius` of xy (a target for `bridge_to`)."""
    h, w = free.shape
    x, y = int(xy[0]), int(xy[1])
    r = int(np.ceil(radius))
    ys, xs = np.ogrid[max(0, y - r):min(h, y + r + 1), max(0, x - r):min(w, x + r + 1)]
    mask = np.zeros_like(free)
    mask[ys, xs] = ((xs - x) ** 2 + (ys - y) ** 2 <= radius ** 2) & free[ys, xs]
    return mask


def shared_frontier(view: RobotView, block: int = 40, min_cells: int = 3, most: int = 24) -> list[list[int]]:
    """The robot's frontier as cluster points (pursuit's clusters), nearest first: teammates
    that finish before it look for it there (`handover`)."""
    reps, _ = frontier_clusters(view.belief.frontier, block, min_cells)
    if len(reps) == 0:
        return []
    order = np.argsort(np.hypot(*(reps - np.asarray(view.position[:2])).T), kind="stable")[:most]
    return [[int(reps[i, 0]), int(reps[i, 1])] for i in order]


def stay_is_idle(obs: Observation) -> bool:
    """Whether staying on the current node would idle: some node has utility left and the robot
    has somewhere else to go (slot 1 on)."""
    return bool(obs.neighbor_mask[1:].any() and (obs.features[:, FEATURES.index("utility")] > 0).any())


def stay_is_owed(obs: Observation) -> bool:
    """Whether staying would keep map from a teammate: the robot can move and the map-surplus
    feature is positive somewhere (a known teammate's map is behind by at least dM_min)."""
    return bool(obs.neighbor_mask[1:].any() and (obs.features[:, FEATURES.index("map_surplus")] > 0).any())


def heading(g: CombinedGraph, obs: Observation, node: int) -> tuple[int, int] | None:
    """Where a move to `node` heads, shared with teammates as intent["heading"]: of the
    nodes with utility not visited yet that the move brings closer (along the graph), the one with
    the best utility per distance (nearest's score: sqrt(utility) / (distance + 10)); None when the
    move brings none closer (a robot staying put heads nowhere).

    Not simply the nearest utility node: that is usually the chosen node itself, so the robot's
    own_goal would mark where it stands and its claims only its own surroundings, unlike the goals
    its teacher shared in training (a student trained so stood still on its own goal)."""
    current = int(obs.current_index)
    if node == current:
        return None
    f = obs.features
    candidates = (f[:, FEATURES.index("utility")] > 0) & (f[:, FEATURES.index("guidepost")] == 0)
    if not candidates.any():
        return None
    d_cur, _ = g.dijkstra(current)
    d_nb, _ = g.dijkstra(node)
    closer = candidates & np.isfinite(d_cur) & (d_nb < d_cur - 1e-6)
    if not closer.any():
        return None
    score = np.where(closer, np.sqrt(np.maximum(g.utility, 0)) / (d_cur + 10.0), -np.inf)
    best = int(np.argmax(score))
    return int(g.xy[best, 0]), int(g.xy[best, 1])
