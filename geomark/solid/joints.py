"""The 13 markers from the body's 3-D parts (:mod:`geomark.solid.parts`).

Every marker is placed from the geometry of its own part, in mm in the
CAESAR frame of the prepared scan:

* **ankles, knees**: the leg's section centres (circle fits, right for a
  single view too), at the height of the joint (the ankle's carried down
  the shank's slope from where it is read);
* **hips**: the hip joint centre from the pelvis - its width and depth at
  the joint's height, about its middle between the thighs - as the
  published pelvic regressions place it, at a height read from the buttock
  (or the knees) and the crotch, where the gap between the thighs closes;
* **shoulders**: the acromion - the highest point of the shoulder over the
  arm's axis - moved down by 17 % of its distance to the elbow, the
  constant-offset definition (Rab et al. 2002) the truth markers use; a
  trunk leaning sideways is turned upright about the pelvis to read them;
* **elbows, wrists**: along the arm's centre line, which follows a bent
  arm round its bend (and not the strips of the hip's surface that the
  slabs give the arm beside a hanging forearm), back from the hand's end
  by the hand's length and on between shoulder and wrist;
* **head**: the centre of the sphere through the head's points, which a
  single view finds as well as an all-round scan (there halfway across to
  the middle of the head's outline, which a turn moves the other way),
  offset to the ears along the head's own axis.

The proportions (heights of the knees and ankles, the hand's length, where
the elbow falls between shoulder and wrist, the hip's place in the pelvis)
are fractions of stature or of the part's own size; they are fitted on the
``tune`` population of :mod:`geomark.synth.yardstick` and reported on
``report`` (docs/geomark.md).
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
import typing

import numpy as np
from scipy.ndimage import gaussian_filter1d
from scipy.spatial import cKDTree

from ..markers import FLAG_CUES_DISAGREE, FLAG_INFERRED, MARKER_NAMES
from ..preprocess import connected_pieces, point_spacing
from .parts import MAX_LIMB_WIDTH, centre_line
from .sections import circle_centre, group_quantile, sphere_fit

#: Heights of the ankle and knee joint centres, fractions of stature.
ANKLE_HEIGHT = 0.041
KNEE_HEIGHT = 0.2895
#: Below the knee the calf lies behind the leg's axis, above it the thigh in
#: front: going up, the sections' centre moves forwards fastest (smoothed
#: over KNEE_SMOOTH) in KNEE_BAND, KNEE_BEND_BELOW under the joint. The knee's
#: height weighs that bend by KNEE_BEND_WEIGHT and KNEE_HEIGHT by the rest:
#: the two cues' errors are independent (correlation -0.04 on the tune
#: population's 210 four-head knees, sd 11.3 mm for the bend and 16.3 for
#: the fraction), so each is weighed by the other's variance. A single view
#: sees only the front halves of the sections: its bend lies
#: SINGLE_VIEW_KNEE[1] lower (10 mm on tune's 70 single-view knees, sd 21
#: against 24 for the fraction, correlated 0.26), and it weighs
#: SINGLE_VIEW_KNEE[0] by the same rule. All of stature.
KNEE_BAND = (0.25, 0.33)
KNEE_SMOOTH = 0.01
KNEE_BEND_BELOW = 0.0185
KNEE_BEND_WEIGHT = 0.675
SINGLE_VIEW_KNEE = (0.59, 0.0057)
#: The leg's centre at the ankle is read on the shank this far above it (of stature).
ANKLE_READ = 0.035
#: ... and carried down to the ankle's height along the shank's slope across
#: (x against height of its section centres from there up to SHANK_TOP of
#: stature, below the calf): legs spread with the feet apart lean inwards
#: at the top, so a section read higher up lies medial of the ankle (on tune
#: the ankles came out too near the midline by 0.30 mm per cm the feet
#: stood apart, report 0.30 too; the ankles' error 7.3 / 7.2 -> 6.7 / 6.7
#: mm; up to 0.2 H the same, 0.25 H 7.0; the slope in depth made the
#: single views' ankles worse, the shin's front is not the axis).
SHANK_TOP = 0.15
#: The joint centres lie behind (+) the centre of the leg's section at their
#: height by these fractions of its radius (the epicondyles and malleoli are
#: not centred on the calf and the kneecap).
KNEE_BACK = 0.3
ANKLE_BACK = -0.33
#: ... and, seen from the front only, this much further back (tune population:
#: the single views' knees and ankles came out 7-9 mm in front, as on report).
#: The ankles need more (why more than the knees was not measured): with
#: 0.2 they were still 4.7 mm in front on tune's 35 single views and 5.3 on
#: report's 80; 0.35 took tune's from 8.3 to 7.0 mm (0.3 and 0.4: 7.2,
#: 7.0) and report's from 8.9 to 7.2.
SINGLE_VIEW_LEG_BACK = 0.2
SINGLE_VIEW_ANKLE_BACK = 0.35
#: Hip joint centre height, without a back to read: HIP_HEIGHT[0] * stature
#: + HIP_HEIGHT[1] * the knees' mean height. In ANSUR II's 6,068 adults
#: trochanterion height is 0.2162 stature + 1.0598 lateral femoral
#: epicondyle height (rms 20 mm, against 26 for stature alone). The offset
#: is fitted on the scans the rule is for, the tune population's single
#: views: with the knees they find (a little low), the joint centre comes
#: out 0.0024 of stature above it (rms 24 mm there; the 0.0021 under it
#: fitted when the rule served every scan left them 7.6 mm low).
HIP_HEIGHT = (0.2186, 1.0598)
#: With the back seen, from the buttock's height - where it protrudes most,
#: the maximum of the back profile between the crotch and the small of the
#: back (the profile's minimum in LUMBAR_BAND, of stature). In ANSUR II
#: trochanterion height is BUTTOCK_RULE[0] * stature + BUTTOCK_RULE[1] *
#: buttock height + BUTTOCK_RULE[2] mm (rms 12.9 mm over 6,068 adults: the
#: buttock is the surface cue of the hip); the joint centre lies
#: HIP_UNDER_TROCHANTERION of stature under it (tune population).
BUTTOCK_RULE = (0.110, 0.804, -6.1)
LUMBAR_BAND = (0.56, 0.70)
HIP_UNDER_TROCHANTERION = 0.0143
#: The crotch, seen from any side that looks between the legs: the lowest
#: height from which the gap between the thighs stays closed (no empty
#: stretch wider than CROTCH_GAP point spacings within CROTCH_NEAR of the
#: midline) for CROTCH_CLOSED, in slabs of CROTCH_SLAB (or CROTCH_SLAB_SPACINGS
#: point spacings, for a sparse view's rows), searched in CROTCH_BAND; all of
#: stature. In ANSUR II crotch height is the best single predictor of
#: trochanterion height (rms 18.4 mm, against 26.1 for stature and 20.0 for
#: stature and the knee). A gap that closes lower than CROTCH_LOWEST is the
#: thighs meeting, not the crotch (0.449 of stature is ANSUR II's 1st
#: percentile, 0.436 its 0.1st); then the crotch is not used. Otherwise the
#: hip joint centre's height is CROTCH_WEIGHT of (crotch + CROTCH_TO_HIP) and
#: the rest the rule above (tune population: the four-head scans' median
#: joint centre is 0.0395 of stature above the crotch found; the hips' mean
#: error went from 16.2 to 14.4 mm and the mean over all markers from 12.03
#: to 11.76; weights 0.4-0.7 gave the same mean within 0.04 mm, the lowest
#: crotch at 0.44 or 0.46 of stature 0.06 mm more).
CROTCH_BAND = (0.33, 0.56)
CROTCH_NEAR = (0.03, 0.06)
CROTCH_SLAB = 0.006
CROTCH_SLAB_SPACINGS = 1.5
CROTCH_GAP = 1.5
CROTCH_CLOSED = 0.04
CROTCH_LOWEST = 0.45
CROTCH_TO_HIP = 0.0395
CROTCH_WEIGHT = 0.6
HIP_WIDTH = 0.42
#: The hips are placed from the pelvis' middle across (:func:`pelvis_middle`):
#: halfway between the thighs, each at the median centre of its sections
#: within THIGH_TOP of stature below the crotch. Before, an all-round scan
#: took the middle of the pelvis band's width, and a single view, whose band
#: still holds the hands at its sides, the trunk's midline, which a lean of
#: the trunk carries off the pelvis (tune's single-view hips came out
#: 2.6 mm too far towards the side leant to per degree, report's 2.3).
#: Tune: hips 14.0 / 14.6 -> 13.9 / 14.0 mm (0.03 and 0.08 H the same
#: within 0.01 mm).
THIGH_TOP = 0.05
#: The pelvis' depth is read within this share of its half width of the midline.
PELVIS_CENTRAL = 0.6
HIP_DEPTH = 0.31
#: A single view sees only the pelvis' front; its depth is then this
#: fraction of its width (median of the all-round tune scans: 0.63).
PELVIS_DEPTH_PER_WIDTH = 0.63
#: The hand is the widest section of the arm within PALM of its end, the
#: wrist the narrowest within WRIST_SEARCH before it. That narrowest section
#: lies about 10 mm above the wrist joint and on 15 mm steps of the centre
#: line, so it is averaged with the point a forearm's length from the
#: elbow when the two agree within AGREE (all of stature; on the tune
#: population the wrists' mean error fell from 33.2 to 30.5 mm, against 34 for
#: the narrowest section alone).
PALM = 0.07
WRIST_SEARCH = 0.10
#: Two places found for a joint along an arm's centre line, by different
#: cues, agree when their path lengths differ by less than this (of
#: stature); only then are they weighed together.
AGREE = 0.04
#: The wrist lies HAND_LENGTH (of stature) back along the centre line from
#: its end at the fingertips (ANSUR II: hand length is 0.110 +- 0.004 of
#: stature; the line's last step ends a little short of the tips). Where
#: that agrees with the wrist from the elbow within AGREE, the two are
#: weighed HAND_WEIGHT : 1 - HAND_WEIGHT (tune population: the wrists' mean
#: error fell from 19.9 to 15.9 mm; the fingertips alone gave 28, as where the
#: hand is lost against the thigh the line ends short of them).
HAND_LENGTH = 0.108
HAND_WEIGHT = 0.7
#: The elbow lies this far (of stature) from the shoulder joint centre.
UPPER_ARM = 0.136
#: The epicondyles flank the olecranon, the medial one the more prominent:
#: the elbow joint centre lies behind (+y) and inwards of the centre of the
#: arm's section by these fractions of the arm's radius (tune population:
#: the elbows' mean error 29 mm with neither, 21 with the circle fit and
#: the move back, 19.8 with the move inwards too; refitted on the
#: populations without hands inside the body: 0.5 back put tune's elbows
#: 4 mm too far back, and 0.3-0.5 give 14.7 / 14.5 / 14.9 mm).
ELBOW_BACK = 0.4
ELBOW_IN = 0.3
#: The wrist lies this far (of stature) from the elbow.
FOREARM = 0.179
#: Going back from the wrist a hand's length from the fingertips, the
#: elbow lies a forearm's length up the line too; where that agrees with the
#: elbow from the shoulder within AGREE, it is weighed ELBOW_FROM_HAND
#: against it (tune population: the elbows' mean error fell from 17.3 to
#: 15.9 mm). The wrist is still measured from the shoulder's elbow, whose
#: error is independent of the fingertips'.
ELBOW_FROM_HAND = 0.3
#: Those path lengths assume a straight arm. Where it bends at the elbow the
#: shoulder's cue overshoots down the forearm: UPPER_ARM d more than the arm's
#: reaches sqrt(2 L d) past a right-angled elbow (L the upper arm; 90 mm for
#: 18 mm), and the wrist a forearm on from there lies on the hand. An arm
#: whose chords anchor-elbow and elbow-wrist (the hand's) meet at ELBOW_BEND
#: degrees or more has its elbow where both lengths fit best instead (the
#: two spheres about the anchor and the wrist: at a right angle each cue's
#: error moves the elbow along its own limb only), the wrist measured from
#: it. Searched every BEND_STEP mm of the line. Chosen on 239 subjects of
#: the tune population (tune 140 and a third draw of 99): 15-35 degrees
#: took their mean from 11.226 to 11.18-11.19 mm, 25 the least (11.177;
#: tune 140 alone 11.135 -> 11.134, the third draw 11.354 -> 11.238);
#: without the bend test 11.246 (straight arms whose hand cue was off).
ELBOW_BEND = 25.0
BEND_STEP = 2.0
#: A forearm was followed when the centre line reaches this share of its
#: length beyond the elbow; else the wrist is inferred. A wrist whose centre
#: line jumps more than FOREARM_GAP of stature on its way from the elbow, or
#: that lies on such a jump (a part of the forearm not seen), is flagged
#: inferred too: on the tune
#: population that flags 2 of 40 clean left wrists and 39 of 40 with the
#: middle of the forearm removed, every one more than 100 mm off among them.
FOREARM_SEEN = 0.8
FOREARM_GAP = 0.05
#: A forearm seen for less than its length has its wrist placed on along
#: the forearm's main direction, read without the last FOREARM_END of
#: stature of its line (two 15 mm steps), where the line can turn off the
#: arm as its end is lost against the hip (tune: 5 wrists, 41.6 -> 32.2 mm).
FOREARM_END = 0.02
#: Pieces of an arm (on a grid of STRAY_CELL mm) holding less than
#: STRAY_SHARE of its points are stray returns, not arm: one above the arm
#: would start its centre line.
STRAY_CELL = 25.0
STRAY_SHARE = 0.01
#: A centre-line point beyond an upper arm's length along the line whose
#: points lie, ON_TRUNK of them, within TRUNK_TOUCH (of stature; 1.25 of
#: the parts' slabs, so the trunk's points in the slabs above and below
#: count) of the trunk's points is on the trunk's surface; TRUNK_RUN or more
#: such points in a row are a strip of the hip or the buttock taken with
#: the arm beside a hanging hand, not the arm itself, which touches the
#: trunk on one side only. The arm's points and line lose them.
TRUNK_TOUCH = 0.0075
ON_TRUNK = 0.9
TRUNK_RUN = 3
#: The shoulder joint centre lies SHOULDER_LATERAL[0] * stature +
#: SHOULDER_LATERAL[1] * (the shoulders' half breadth in SHOULDER_BAND, of
#: stature) from the midline, and SHOULDER_DROP * stature under the top of
#: the shoulder 10 mm lateral of it (the acromion). Fitted on the tune
#: population (residual 14 mm lateral; the drop 0.025 +- 0.003 of
#: stature, 17 % of a typical acromion-elbow distance of 0.15).
SHOULDER_BAND = (0.81, 0.83)
SHOULDER_LATERAL = (0.0535, 0.4447)
SHOULDER_DROP = 0.0252
#: An arm raised further than SHOULDER_ARM_ANGLE (degrees from the vertical)
#: puts the joint SHOULDER_RAISED of stature nearer the midline than the
#: breadth says, per unit of the sine of the upper arm's angle above that
#: angle's (tune populations, 140 subjects: the shoulders' lateral error
#: fell from 15.5 to 12 mm sd; correcting their height too made the arm's
#: joints worse).
SHOULDER_ARM_ANGLE = 22.0
SHOULDER_RAISED = 0.015
#: That shoulder is the arm chain's anchor (the elbow and wrist constants
#: were fitted with it). The shoulder marker moves on from it by
#: SHOULDER_WITH_ARM (backwards, up; of stature) per unit of the sine of
#: the upper arm's angle beyond SHOULDER_ARM_ANGLE, subtracted: the further
#: the arm is raised, the further the joint lies in front of and above the
#: cues (the slopes of the anchor's error on the tune populations' 277
#: arms, whose error at 22 degrees is under 0.001).
SHOULDER_WITH_ARM = (-0.0054, -0.0034)
#: The marker's lateral place is read from its own band, BAND_BELOW_TOP of
#: stature below the top of the shoulder (the acromion above the anchor),
#: not from SHOULDER_BAND at fixed heights: a shrug lifts the shoulder and
#: puts the deltoid's bulge into a fixed band (on tune the markers came out
#: 5.5 mm too far out for shoulders raised 5-10 degrees, -0.5 for those
#: below 5; on report 9 and 11 for 5-10 and 10-20). It lies MARKER_LATERAL
#: [0] * stature + [1] * (the band's half breadth, less the lean) + the
#: lean - [2] * stature * (the sine beyond SHOULDER_ARM_ANGLE) from the
#: midline, the lean being the band's middle's offset from the trunk's
#: midline: a sideways lean carries the shoulders over the trunk's midline,
#: and a breadth read from the midline takes in only part of it. Fitted on
#: the tune populations' 277 arms (least squares; residual 8.8 mm rms,
#: against 9.8 for the fixed band; with the lean a free term its slope came
#: out 0.39, against the 1 - 0.626 the rule gives it; the band 0.04-0.02 or
#: 0.025-0.005 below the top: 8.9 and 9.1).
BAND_BELOW_TOP = (0.032, 0.012)
MARKER_LATERAL = (0.0263, 0.6264, 0.0222)
#: Where the elbow was found, the upper arm's angle is read from the chain's
#: anchor to the elbow joint in the front view, which follows the true upper
#: arm (correlation 0.989 and a 3 degree sd on tune's 164 four-head arms)
#: better than the centre line's main direction (0.883; 6-15 degrees sd, the
#: most for arms raised 40-50 degrees, whose markers came out 14.5 mm too
#: far out). The marker then lies MARKER_WITH_ELBOW[1] of stature nearer the
#: midline per unit of that angle's sine beyond MARKER_WITH_ELBOW[0]
#: degrees, instead of MARKER_LATERAL[2] per unit beyond SHOULDER_ARM_ANGLE
#: (tune: the shoulders 13.2 -> 12.4 mm; 16 or 18 degrees within 0.01 mm
#: of it, 0.02 or 0.03 a unit 0.25 and 0.07 mm more).
MARKER_WITH_ELBOW = (17.0, 0.025)
#: The head marker (between the ears) lies HEAD_DOWN of stature under the
#: head sphere's centre along the head's axis: from the centre of the neck's
#: section (the head's points within HEAD_AXIS_FROM of stature above the
#: neck) to the sphere's centre, in the frontal plane, so a head tilted
#: sideways carries the ears sideways (tune population: the head's error
#: 3.8 -> 3.4 mm on the four-head scans, 10.9 -> 10.2 on the single views;
#: half the tilt read gave 3.5 and 10.5).
HEAD_DOWN = 0.008
HEAD_AXIS_FROM = 0.02
#: ... and, on an all-round scan, this much further forward: the sphere's
#: centre lies 4.2 mm (sd 0.7) behind the marker on tune's 105 four-head
#: scans. A single view's sphere, fitted to the face alone, lies in front
#: by an amount that differs between the populations: it gets none.
HEAD_FORWARD = 0.0024
#: A single view's head is placed across halfway between the sphere's
#: centre and the middle of its outline (2nd to 98th percentile across)
#: within HEAD_OUTLINE_BAND of stature of the sphere centre's height. On
#: tune's 35 single views, as the head turns, the sphere fitted to the face
#: moves across by +0.33 mm a degree of turn and the outline's middle by
#: -0.33; their mean by 0.00, and its error across fell from 4.2 to 1.6 mm
#: rms (the head's error 10.2 -> 9.3 mm; bands of 0.01 and 0.03 gave 1.7).
#: On a four-head scan the sphere is fitted to the whole head and does not
#: move with its turn (-0.09 mm a degree); there the mean made tune worse.
HEAD_OUTLINE_BAND = 0.02
#: A single view's shoulder and wrist markers are moved on by these (outwards,
#: backwards, up; of stature): on tune's 35 single views (70 arms) they came
#: out by these amounts too near the midline, low (shoulders) and in front
#: (wrists), mean over the arms; on its four-head scans by under 0.0015.
#: (Why was not measured. Seen from the front the top and the sides of a
#: silhouette lose about half a pixel, 4-5 mm; the wrists' depth, a front
#: half moved back by pi r / 4, reads their radius across the view, which
#: also loses a pixel.)
SINGLE_VIEW_SHIFT = {"shoulder": (0.0034, 0.0, 0.0030), "wrist": (0.0039, 0.0033, 0.0)}
#: A trunk leaning sideways is measured from the middle of the pelvis' band
#: at LEAN_PELVIS of stature (about the hip joints' height) to the middle of
#: the neck, and the shoulder markers are read on it turned upright about
#: that point: the rules for the shoulder's breadth and top were made for
#: an upright trunk, and on tune's scans their markers came out 1.9-2.3 mm
#: too near the midline and 2.1-2.5 mm too high per degree of lean towards
#: their side (after: -0.4 and -0.4 to -0.5; on tune's 105 four-head scans
#: the angle follows the lean with a slope of 1.08 and a 1.3 degree sd).
LEAN_PELVIS = 0.53


def joint_markers(parts, points):
    """The 13 markers of a body's parts.

    Parameters
    ----------
    parts : geomark.solid.parts.Parts
    points : (n, 3) float
        The body's points (the prepared scan) the parts came from.

    Returns
    -------
    (13, 3) float, dict of str to list of str
        Markers in :data:`~geomark.markers.MARKER_NAMES` order and their
        flags: ``"inferred"`` for an elbow (wrist) placed straight below the
        shoulder (elbow) when the arm (forearm) was not found, across a gap
        in the arm seen, (an elbow) at the top of an arm seen only below it,
        or (a wrist) beyond the end of the forearm seen;
        ``"cues_disagree"`` for a wrist whose two cues, a forearm from the
        elbow and a hand back from the fingertips, disagree
        (:func:`arm_joints`); ``"not_found"`` (and nan) where a part was
        missing altogether.
    """
    h = parts.stature
    out = dict.fromkeys(MARKER_NAMES, np.full(3, np.nan))
    flags = {name: [] for name in MARKER_NAMES}
    # a single view's circle fits centre the front halves of the leg's
    # sections, which are flatter than circles: the centres come out in front
    view = 0.0 if parts.all_round else SINGLE_VIEW_LEG_BACK
    ankle_view = 0.0 if parts.all_round else SINGLE_VIEW_ANKLE_BACK
    for side, name in ((1, "left"), (-1, "right")):
        leg = parts.legs[side]
        out[f"{name}_ankle"] = _leg_joint(
            leg, ANKLE_HEIGHT * h, ANKLE_READ * h, ANKLE_BACK + ankle_view, h
        )
        out[f"{name}_knee"] = _leg_joint(
            leg, knee_height(leg, h, parts.all_round), 0.0, KNEE_BACK + view, h
        )
    hip_z = hip_height(parts, points, np.mean([out["left_knee"][2], out["right_knee"][2]]))
    # the shoulder markers of a leaning trunk are read on it turned upright
    # (the arm chain's elbow and wrist stay in the scan's frame: their
    # constants were fitted with its anchor, and turning them made tune worse).
    # The upright arm's centre line is traced again, about 7 ms an arm, as
    # far as the chain's anchor needs it (not its end at the hand). Turning
    # the line already traced would save that, but the line starts at the
    # arm's highest point, which the turn moves: not tried
    angle, pivot = trunk_lean(parts)
    upright, upright_points = _turned_upright(parts, points, angle, pivot)
    for side, name in ((1, "left"), (-1, "right")):
        out[f"{name}_hip"] = hip_centre(parts, side, hip_z)
        shoulder, elbow, wrist, arm_flags = arm_joints(parts, side, points)
        if upright is not parts:
            turned_elbow = None if elbow is None else _turned(elbow, -angle, pivot)
            marker = upright_shoulder(upright, side, upright_points, turned_elbow)
            shoulder = _turned(marker, angle, pivot)
        for joint, joint_flags in arm_flags.items():
            flags[f"{name}_{joint}"].extend(joint_flags)
        if elbow is None:
            # no arm to follow: hanging straight down from the shoulder
            elbow = shoulder - np.array([0.0, 0.0, UPPER_ARM * h])
            flags[f"{name}_elbow"].append(FLAG_INFERRED)
        if wrist is None:
            # no forearm followed (lost against the body): straight down
            wrist = elbow - np.array([0.0, 0.0, FOREARM * h])
            if FLAG_INFERRED not in arm_flags.get("wrist", ()):
                flags[f"{name}_wrist"].append(FLAG_INFERRED)
        out.update({f"{name}_shoulder": shoulder, f"{name}_elbow": elbow, f"{name}_wrist": wrist})
    out["head"] = head_centre(parts)
    if not parts.all_round:
        for (side, name), (joint, shift) in itertools.product(
            ((1, "left"), (-1, "right")), SINGLE_VIEW_SHIFT.items()
        ):
            out[f"{name}_{joint}"] = out[f"{name}_{joint}"] + np.multiply(shift, [side, 1, 1]) * h
    for name, point in out.items():
        if not np.all(np.isfinite(point)):
            flags[name].append("not_found")
    return np.array([out[name] for name in MARKER_NAMES]), flags


def trunk_lean(parts):
    """The trunk's sideways lean: the angle (radians, from the vertical,
    positive towards +x) of the line from the pelvis' middle at
    :data:`LEAN_PELVIS` of stature to the neck's middle just above
    ``parts.neck``, and that pelvis point (x, z) it turns about; 0 where
    either has fewer than 10 points."""
    h = parts.stature
    pelvis_z = LEAN_PELVIS * h
    band = parts.torso[np.abs(parts.torso[:, 2] - pelvis_z) < 0.015 * h]
    neck = _neck_section(parts)
    if len(band) < 10 or len(neck) < 10:
        return 0.0, np.array([parts.midline, pelvis_z])
    pelvis_x, neck_x = _middle_across(band), _middle_across(neck)
    angle = float(np.arctan2(neck_x - pelvis_x, parts.neck - pelvis_z))
    return angle, np.array([pelvis_x, pelvis_z])


def _neck_section(parts):
    """The head's points within :data:`HEAD_AXIS_FROM` of stature above the
    neck: the neck's section, which the head's axis and the trunk's lean
    start from."""
    return parts.head[parts.head[:, 2] < parts.neck + HEAD_AXIS_FROM * parts.stature]


def _middle_across(points):
    """The middle of points across (x): halfway between their 2nd and 98th
    percentiles, which a stray point at one side does not move."""
    return float(np.mean(np.quantile(points[:, 0], [0.02, 0.98])))


def _turned(p, angle, pivot):
    """Points (..., 3) turned by ``angle`` (radians, +x over +z) in the
    frontal plane about ``pivot`` (x, z)."""
    p = np.array(p, dtype=np.float64)
    c, s = np.cos(angle), np.sin(angle)
    x, z = p[..., 0] - pivot[0], p[..., 2] - pivot[1]
    p[..., 0] = pivot[0] + c * x + s * z
    p[..., 2] = pivot[1] - s * x + c * z
    return p


def _turned_upright(parts, points, angle, pivot):
    """The parts and points the shoulder markers are read on: turned by
    -``angle`` about ``pivot``, the midline through it (the same objects
    when there is no lean)."""
    if angle == 0.0:
        return parts, points
    turn = functools.partial(_turned, angle=-angle, pivot=pivot)
    upright = dataclasses.replace(
        parts,
        midline=float(pivot[0]),
        arms={side: turn(arm) for side, arm in parts.arms.items()},
        head=turn(parts.head),
        torso=turn(parts.torso),
    )
    return upright, turn(points)


def hip_height(parts, points, knees):
    """The hip joint centres' height: from the buttock where the back was
    scanned, else from stature and the knees' mean height ``knees``."""
    h = parts.stature
    buttock = buttock_height(parts, points) if parts.all_round else None
    if buttock is None:
        rule = HIP_HEIGHT[0] * h + HIP_HEIGHT[1] * knees
    else:
        a, b, c = BUTTOCK_RULE
        rule = a * h + b * buttock + c - HIP_UNDER_TROCHANTERION * h
    crotch = crotch_height(parts, points)
    if crotch is None:
        return rule
    return CROTCH_WEIGHT * (crotch + CROTCH_TO_HIP * h) + (1 - CROTCH_WEIGHT) * rule


def crotch_height(parts, points):
    """Height where the gap between the thighs closes, mm, or None.

    Per slab of :data:`CROTCH_SLAB` (at least :data:`CROTCH_SLAB_SPACINGS`
    point spacings; half a slab apart) in
    :data:`CROTCH_BAND`, the widest empty stretch between the points within
    ``CROTCH_NEAR[1]`` of the midline whose middle lies within
    ``CROTCH_NEAR[0]`` of it; a slab is closed when that stretch is under
    :data:`CROTCH_GAP` point spacings. The crotch is the lowest closed slab
    from which :data:`CROTCH_CLOSED` of closed slabs follow; None when there
    is none, or when it lies under :data:`CROTCH_LOWEST` (thighs that meet).
    """
    h = parts.stature
    # the voxel-count spacing of the whole scan (the thresholds were fitted
    # with it; find_parts' nearest-neighbour spacing is another measure)
    spacing = point_spacing(points)
    # a sparse scan's slabs must hold whole rows of points
    step = max(CROTCH_SLAB * h, CROTCH_SLAB_SPACINGS * spacing)
    lows = np.arange(CROTCH_BAND[0] * h, CROTCH_BAND[1] * h, step / 2)
    x = points[:, 0] - parts.midline
    near = (np.abs(x) < CROTCH_NEAR[1] * h) & (points[:, 2] >= lows[0])
    near &= points[:, 2] < lows[-1] + step
    x, z = x[near], points[near, 2]
    reach = CROTCH_NEAR[1] * h
    widest = CROTCH_GAP * spacing
    closed = np.zeros(len(lows), dtype=bool)
    for k, low in enumerate(lows):
        edges = np.concatenate([[-reach], np.sort(x[(z >= low) & (z < low + step)]), [reach]])
        middles = (edges[1:] + edges[:-1]) / 2
        central = np.abs(middles) < CROTCH_NEAR[0] * h
        closed[k] = not central.any() or np.diff(edges)[central].max() < widest
    run = int(round(CROTCH_CLOSED * h / (step / 2)))
    # closed[k] and the run after it all closed
    starts = np.flatnonzero(np.convolve(closed, np.ones(run, dtype=int), "valid") == run)
    if not len(starts):
        return None
    crotch = float(lows[starts[0]] + step / 2)
    return crotch if crotch >= CROTCH_LOWEST * h else None


def buttock_height(parts, points, step=0.002, smooth=0.006):
    """Height of the buttock's greatest backward protrusion, mm, or None.

    The back profile is the 99th percentile of y (backwards) of the points
    within a tenth of stature of the midline (between the arms), per
    ``step`` of stature, smoothed over ``smooth``. Going up from the crotch
    it rises to the buttock, falls to the small of the back and rises again
    to the shoulder blades: the buttock is its highest point below the
    small of the back (the lowest point in :data:`LUMBAR_BAND`). None when
    the profile has no such maximum inside its range (a back not seen).
    """
    h = parts.stature
    low = max(parts.crotch, 0.40 * h)
    levels = np.arange(low, LUMBAR_BAND[1] * h, step * h)
    near = np.abs(points[:, 0] - parts.midline) < 0.10 * h
    near &= (points[:, 2] >= levels[0]) & (points[:, 2] < levels[-1] + step * h)
    if len(levels) < 10 or near.sum() < 100:
        return None
    level = np.floor((points[near, 2] - levels[0]) / (step * h)).astype(int)
    back = group_quantile(level, points[near, 1], len(levels), 0.99, least=5)
    seen = np.isfinite(back)
    if seen.sum() < 0.8 * len(levels):
        return None
    back = gaussian_filter1d(np.interp(levels, levels[seen], back[seen]), smooth / step)
    lumbar_band = levels >= LUMBAR_BAND[0] * h
    lumbar = levels[lumbar_band][np.argmin(back[lumbar_band])]
    below = np.flatnonzero(levels < lumbar)
    if len(below) < 3:
        return None
    top = below[np.argmax(back[below])]
    if top in (below[0], below[-1]):
        return None  # no maximum between the crotch and the small of the back
    return float(levels[top] + step * h / 2)


def pelvis_middle(parts):
    """The pelvis' middle across (x, mm): halfway between the thighs, each
    at the median centre of its sections within :data:`THIGH_TOP` of
    stature below its top (the crotch). Neither a lean of the trunk above
    nor hands at the pelvis' sides move it."""
    h = parts.stature
    thighs = [leg[leg[:, 0] >= leg[-1, 0] - THIGH_TOP * h] for leg in parts.legs.values()]
    return float(np.mean([np.median(thigh[:, 1]) for thigh in thighs]))


def hip_centre(parts, side, z):
    """A hip joint centre at height ``z`` from the pelvis' width and depth there."""
    h = parts.stature
    band = parts.torso[np.abs(parts.torso[:, 2] - z) < 0.015 * h]
    if len(band) >= 10:
        right, left = np.quantile(band[:, 0], [0.02, 0.98])
        width = left - right
        middle = pelvis_middle(parts)
        mine = band[side * (band[:, 0] - middle) >= 0]
        outer = np.quantile(side * (mine[:, 0] - middle), 0.98) if len(mine) else 0.0
        # the belly's front and the buttocks lie in the pelvis' middle; its
        # sides can carry a hand or forearm held against them
        central = band[np.abs(band[:, 0] - middle) < PELVIS_CENTRAL * width / 2]
        front, back = np.quantile((central if len(central) >= 10 else band)[:, 1], [0.02, 0.98])
    else:
        # the joint's height falls below the crotch (a low pelvis, or thighs
        # that meet high): there the pelvis is the two thighs' sections
        middle = parts.midline
        tops = {s: leg[np.argmin(np.abs(leg[:, 0] - z))] for s, leg in parts.legs.items()}
        outer = side * (tops[side][1] - middle) + tops[side][3]
        tops = tops.values()
        front = min(t[2] - t[3] for t in tops)
        back = max(t[2] + t[3] for t in tops)
        width = max(t[1] + t[3] for t in tops) - min(t[1] - t[3] for t in tops)
    if not parts.all_round:
        back = front + PELVIS_DEPTH_PER_WIDTH * width
    x = middle + side * HIP_WIDTH * outer
    return np.array([x, front + HIP_DEPTH * (back - front), z])


def arm_joints(parts, side, points):
    """Shoulder, elbow and wrist of one arm, and the flags of the elbow and
    wrist (a dict of ``"elbow"`` / ``"wrist"`` to a tuple of flags):
    ``inferred`` where one was placed across a gap in the arm (a part of it
    not seen: the upper arm for both, the forearm for the wrist), the
    elbow at the top of an arm seen only below it, or the wrist beyond the
    end of the forearm seen; ``cues_disagree`` where the
    wrist a forearm from the elbow and the one a hand's length back from
    the fingertips are :data:`AGREE` or more apart along the line. Elbow
    and wrist are None when the arm was not found, the wrist None when the
    forearm was not."""
    h = parts.stature
    arm = arm_line(parts, side, points)
    if arm is None:  # no arm, or too little of one
        anchor = shoulder_centre(parts, side, points)
        return shoulder_marker(parts, side, points, anchor, None), None, None, {}
    cloud, line, along, shoulder, upper_arm_sin, radius = arm
    # the elbow is looked for no nearer the arm's end than a hand's length
    hand_along = along[-1] - HAND_LENGTH * h
    elbow, elbow_along, step = _at_distance(line, along, shoulder, UPPER_ARM * h, 0.0, hand_along)
    if step is None:
        # no hand beyond the elbow (the arm seen ends in the forearm)
        elbow, elbow_along, step = _at_distance(
            line, along, shoulder, UPPER_ARM * h, 0.0, along[-1]
        )
    if step is None:  # the arm seen ends short of its elbow
        return shoulder_marker(parts, side, points, shoulder, upper_arm_sin), None, None, {}
    # an elbow placed across a gap in the arm seen (a sparse single view) was
    # not seen; nor was one at the arm's top, already an upper arm from the
    # shoulder (the upper arm lost in the trunk): it is the top of the forearm
    flags = {"elbow": set(), "wrist": set()}
    if step > FOREARM_GAP * h:
        flags["elbow"].add(FLAG_INFERRED)
        flags["wrist"].add(FLAG_INFERRED)
    elif step == 0.0:
        flags["elbow"].add(FLAG_INFERRED)
    from_shoulder, from_shoulder_along = elbow, elbow_along
    bent = _bent_elbow(line, along, shoulder, hand_along, h)
    if bent is None:
        elbow_along = _elbow_from_hand(line, along, elbow_along, hand_along, h)
    else:
        # at the bend the two cues fix the elbow together: the wrist is
        # measured from it, not from the shoulder's elbow down the forearm
        elbow_along = from_shoulder_along = bent
        from_shoulder = _on_line(line, along, bent)
    elbow = _on_line(line, along, elbow_along)
    # the elbow's section is centred by a circle fit (an arm against the trunk
    # loses its inner side to it), then moved back to the epicondyles
    elbow_joint = limb_centre(cloud, line, elbow, radius) + radius * np.array(
        [-side * ELBOW_IN, ELBOW_BACK, 0.0]
    )
    marker = shoulder_marker(parts, side, points, shoulder, upper_arm_sin, elbow=elbow_joint)
    beyond = along >= elbow_along
    if np.linalg.norm(line[beyond] - elbow, axis=1).max() < FOREARM_SEEN * FOREARM * h:
        return marker, elbow_joint, None, _sorted_flags(flags)
    wrist, wrist_along, step = _at_distance(
        line, along, from_shoulder, FOREARM * h, from_shoulder_along, along[-1]
    )
    if step is None:
        # the forearm seen ends short of a forearm's length (its end lost
        # against the hip): the wrist goes on along its main direction, a
        # guess beyond what was seen
        last = max(along[-1] - FOREARM_END * h, from_shoulder_along + FOREARM_END * h)
        seen = (along >= from_shoulder_along) & (along <= last)
        wrist = _along_the_forearm(line[seen], from_shoulder, FOREARM * h)
        wrist_along = from_shoulder_along + FOREARM * h
        flags["wrist"].add(FLAG_INFERRED)
    # a wrist placed on a jump of the line, or beyond one, was not seen
    on_a_jump = step is not None and step > FOREARM_GAP * h
    forearm = line[(along >= elbow_along) & (along <= wrist_along)]
    if on_a_jump or _largest_step(forearm) > FOREARM_GAP * h:
        flags["wrist"].add(FLAG_INFERRED)
    narrowest = wrist_section(along, section_radii(cloud, line), h)
    if narrowest is not None and abs(along[narrowest] - wrist_along) < AGREE * h:
        wrist_along = (wrist_along + along[narrowest]) / 2
        wrist = (wrist + line[narrowest]) / 2
    # a hand's length back from the fingertips, where the line reaches them
    # (it ends short of them when the hand is lost against the thigh)
    if abs(hand_along - wrist_along) < AGREE * h:
        wrist = _on_line(line, along, HAND_WEIGHT * hand_along + (1 - HAND_WEIGHT) * wrist_along)
    else:
        # the wrist from the elbow stands (on tune it is the nearer of the
        # two 34 times in 36 when they disagree), but one of the two chains,
        # shoulder-elbow-wrist or fingertips-wrist, went wrong
        flags["wrist"].add(FLAG_CUES_DISAGREE)
    return marker, elbow_joint, wrist, _sorted_flags(flags)


class ArmLine(typing.NamedTuple):
    """An arm as its joints are read from it (:func:`arm_line`)."""

    cloud: np.ndarray  #: the arm's points, without strays and what follows the hand
    line: np.ndarray  #: its centre line, (j, 3)
    along: np.ndarray  #: the line's path lengths, (j,)
    anchor: np.ndarray  #: the arm chain's shoulder joint centre (:func:`shoulder_centre`)
    upper_arm_sin: float | None  #: the sine of the upper arm's angle from the vertical
    radius: float  #: the arm's radius (:func:`arm_radius`)


def arm_line(parts, side, points, *, to_the_hand=True):
    """The arm's centre line and chain anchor as :func:`arm_joints` reads
    them, None when the arm cannot be followed (a line of fewer than 6
    points or shorter than 20 % of stature). A single view's line and
    anchor are moved back to the arm's axis. The line ends at the hand and
    leaves out the strips of the trunk's surface beside the forearm unless
    ``to_the_hand`` is False: the anchor and the upper arm's angle, read
    before, are the same either way."""
    h = parts.stature
    cloud, line, along = arm_centre_line(parts.arms[side], h)
    if len(line) < 6 or along[-1] < 0.2 * h:
        return None
    upper_arm_sin = upper_arm_angle(cloud, line, along, side, h)
    shoulder = shoulder_centre(parts, side, points, upper_arm_sin)
    radius = arm_radius(cloud, line)
    if not parts.all_round:
        # a single view sees the front half of the arm, its pixels evenly
        # spaced across the image, so their mean lies pi r / 4 in front of
        # the axis; the shoulder's top is seen from the front as well
        back = np.array([0.0, np.pi / 4 * radius, 0.0])
        line, shoulder = line + back, shoulder + back
    if to_the_hand:
        cloud, line, along = _ending_at_the_hand(cloud, line, along, shoulder, h)
        cloud, line, along = _off_the_trunk(cloud, line, along, parts.torso, h)
    return ArmLine(cloud, line, along, shoulder, upper_arm_sin, radius)


def _ending_at_the_hand(cloud, line, along, shoulder, h):
    """The arm's points and centre line without what the line reaches across
    a jump after the hand: a piece of the thigh or the hip taken with the
    arm, which moved the line's end, and with it the fingertips' wrist and
    elbow, off the hand (tune population: 12 wrists and elbows better by
    2-47 mm, 4 worse by 2-6; the mean 12.86 -> 12.75 mm).

    The hand was seen when the line runs on for half a hand's length past
    the wrist (a forearm from the elbow, an upper arm from the shoulder,
    both reached without a gap); a jump is a step longer than a hand
    (:data:`HAND_LENGTH`): the same hand cannot lie beyond it. Shorter
    jumps within a ragged hand are kept (tune: cut at 0.05 of stature, one
    wrist went from 8 to 72 mm)."""
    elbow, elbow_along, step = _at_distance(line, along, shoulder, UPPER_ARM * h, 0.0, along[-1])
    if step is None or step > FOREARM_GAP * h:
        return cloud, line, along
    _, wrist_along, step = _at_distance(line, along, elbow, FOREARM * h, elbow_along, along[-1])
    if step is None or step > FOREARM_GAP * h:
        return cloud, line, along
    steps = np.linalg.norm(np.diff(line, axis=0), axis=1)
    beyond_the_hand = along[:-1] >= wrist_along + HAND_LENGTH / 2 * h
    jumps = np.flatnonzero((steps > HAND_LENGTH * h) & beyond_the_hand)
    if not len(jumps):
        return cloud, line, along
    keep = jumps[0] + 1
    nearest, _ = _by_line_point(cloud, line)
    return cloud[nearest < keep], line[:keep], along[:keep]


def _off_the_trunk(cloud, line, along, torso, h):
    """The arm's points and centre line without the runs of line points on
    the trunk's surface (:data:`TRUNK_RUN`, :data:`ON_TRUNK`): pieces of the
    hip or the buttock that the slabs gave the arm where a forearm or hand
    lies against them. The line then steps straight across each run, and
    the path lengths beyond it shorten by what the run added."""
    beyond = along >= UPPER_ARM * h  # the arm's top lies against the shoulder
    if len(line) < TRUNK_RUN + 1 or beyond.sum() < TRUNK_RUN:
        return cloud, line, along
    nearest, groups = _by_line_point(cloud, line)
    read = beyond[nearest]
    if not read.any():
        return cloud, line, along
    touch = TRUNK_TOUCH * h
    low, high = cloud[read].min(axis=0) - touch, cloud[read].max(axis=0) + touch
    near = torso[(torso[:, 2] >= low[2]) & (torso[:, 2] <= high[2])]  # heights first: fewer
    near = near[np.all((near >= low) & (near <= high), axis=1)]
    if not len(near):
        return cloud, line, along
    touching = np.zeros(len(cloud), dtype=bool)
    touching[read] = cKDTree(near).query(cloud[read], distance_upper_bound=touch)[0] < touch
    on = np.array([len(g) > 0 and touching[g].mean() >= ON_TRUNK for g in groups]) & beyond
    keep = np.ones(len(line), dtype=bool)
    for run in np.split(np.arange(len(line)), np.flatnonzero(np.diff(on)) + 1):
        if on[run[0]] and len(run) >= TRUNK_RUN:
            keep[run] = False
    if keep.all():
        return cloud, line, along
    kept = np.flatnonzero(keep)
    # each kept point's path length less what the runs before it added
    chord = np.linalg.norm(np.diff(line[kept], axis=0), axis=1)
    added = np.diff(along[kept]) - chord
    along = along[kept] - np.r_[0.0, np.cumsum(np.where(np.diff(kept) > 1, added, 0.0))]
    return cloud[keep[nearest]], line[kept], along


def _sorted_flags(flags):
    """Per joint that has any, its flags as a sorted tuple."""
    return {joint: tuple(sorted(f)) for joint, f in flags.items() if f}


def shoulder_marker(parts, side, points, anchor, upper_arm_sin, *, elbow=None):
    """The shoulder joint centre from the arm chain's ``anchor``
    (:func:`shoulder_centre`): moved back and up with the upper arm's angle
    (:data:`SHOULDER_WITH_ARM`; not when ``upper_arm_sin`` is None), and
    placed sideways by :data:`MARKER_LATERAL` from the breadth of the band
    just below the top of the shoulder (:data:`BAND_BELOW_TOP`), which rises
    with the shoulder when it is shrugged, and with that band's own middle;
    brought in for a raised arm by the angle from the anchor to the
    ``elbow`` joint where one was found (:data:`MARKER_WITH_ELBOW`), else by
    the centre line's (``upper_arm_sin``)."""
    h = parts.stature
    raised = _raised(upper_arm_sin)
    back, up = SHOULDER_WITH_ARM
    marker = anchor - raised * h * np.array([0.0, back, up])
    if not np.isfinite(anchor[2]):
        return marker
    top = anchor[2] + SHOULDER_DROP * h  # the acromion
    z = points[:, 2]
    band = points[(z > top - BAND_BELOW_TOP[0] * h) & (z < top - BAND_BELOW_TOP[1] * h)]
    breadth = _half_breadth(band, side, parts.midline)
    if breadth is None:
        return marker
    low, high = np.quantile(band[:, 0], [0.01, 0.99])
    # a lean moves the band's middle, and the joint with it, off the midline
    lean = side * ((low + high) / 2 - parts.midline)
    lateral = MARKER_LATERAL[0] * h + MARKER_LATERAL[1] * (breadth - lean) + lean
    upper_arm = None if elbow is None else (elbow - anchor)[[0, 2]]
    if upper_arm is not None and np.all(np.isfinite(upper_arm)) and np.hypot(*upper_arm) > 0:
        angle, per_sine = MARKER_WITH_ELBOW
        beyond = side * upper_arm[0] / np.hypot(*upper_arm) - np.sin(np.radians(angle))
        lateral -= per_sine * beyond * h
    else:
        lateral -= MARKER_LATERAL[2] * raised * h
    marker[0] = parts.midline + side * lateral
    return marker


def upright_shoulder(upright, side, points, elbow):
    """The shoulder marker of a leaning trunk, read on its ``upright`` parts
    and ``points`` (:func:`trunk_lean`) with its ``elbow`` turned with them
    (None where it was not found)."""
    arm = arm_line(upright, side, points, to_the_hand=False)
    if arm is None:
        return shoulder_marker(upright, side, points, shoulder_centre(upright, side, points), None)
    return shoulder_marker(upright, side, points, arm.anchor, arm.upper_arm_sin, elbow=elbow)


def _elbow_from_hand(line, along, elbow_along, hand_along, h):
    """The elbow's path length along an arm's centre line, weighed with the
    point a forearm's length back up the line from the wrist a hand's length
    from the fingertips (``hand_along``) where the two agree."""
    if hand_along <= elbow_along:
        return elbow_along
    up = along <= hand_along
    _, back_along, step = _at_distance(
        line[up][::-1], along[up][::-1], _on_line(line, along, hand_along), FOREARM * h,
        -np.inf, np.inf,
    )  # fmt: skip
    if step is None or abs(back_along - elbow_along) >= AGREE * h:
        return elbow_along
    return ELBOW_FROM_HAND * back_along + (1 - ELBOW_FROM_HAND) * elbow_along


def _bent_elbow(line, along, anchor, hand_along, h):
    """The elbow's path length along a centre line that bends at it
    (:data:`ELBOW_BEND`): the line point nearest both to an upper arm's
    length from the chain's ``anchor`` and to a forearm's from the wrist a
    hand's length from the fingertips (``hand_along``), their squared misses
    weighed as :data:`ELBOW_FROM_HAND` weighs the two cues; None where the
    line does not bend there, or a miss is :data:`AGREE` or more."""
    if hand_along <= 0:
        return None
    at = np.arange(0.0, hand_along, BEND_STEP)
    points = _on_line(line, along, at)
    hand = _on_line(line, along, hand_along)
    from_anchor = np.linalg.norm(points - anchor, axis=1) - UPPER_ARM * h
    from_hand = np.linalg.norm(points - hand, axis=1) - FOREARM * h
    k = int(np.argmin((1 - ELBOW_FROM_HAND) * from_anchor**2 + ELBOW_FROM_HAND * from_hand**2))
    if max(abs(from_anchor[k]), abs(from_hand[k])) >= AGREE * h:
        return None
    upper, fore = points[k] - anchor, hand - points[k]
    cos = upper @ fore / (np.linalg.norm(upper) * np.linalg.norm(fore))
    return float(at[k]) if cos <= np.cos(np.radians(ELBOW_BEND)) else None


def _along_the_forearm(forearm, elbow, length):
    """The point ``length`` from ``elbow`` along the main direction of the
    ``forearm``'s line points, from its start towards its end."""
    u = np.linalg.svd(forearm - forearm.mean(axis=0), full_matrices=False)[2][0]
    if u @ (forearm[-1] - forearm[0]) < 0:
        u = -u
    return elbow + length * u


def _on_line(line, along, at):
    """The point of a centre line at path length ``at`` (linear between its
    points): (3,) for a number, (n, 3) for n path lengths."""
    return np.stack([np.interp(at, along, line[:, c]) for c in range(3)], axis=-1)


def arm_centre_line(arm, stature):
    """An arm's points without stray returns, and its centre line (points and
    path lengths, :func:`~geomark.solid.parts.centre_line`), each step of
    which keeps to within a limb's width (:data:`MAX_LIMB_WIDTH`) of the
    line so far: pieces of the hip or the thigh taken with the arm beside a
    hanging hand do not pull it off the arm (tune population: the wrists'
    mean error fell from 24.7 to 20.9 mm)."""
    cloud = without_strays(arm)
    if len(cloud) < 30:
        return cloud, np.zeros((0, 3)), np.zeros(0)
    line, along = centre_line(cloud, reach=MAX_LIMB_WIDTH * stature)
    return cloud, line, along


def without_strays(cloud, cell=STRAY_CELL):
    """A part's points without those in tiny pieces of their own (stray
    returns by the skin that survived preprocessing): pieces, on a 3-D grid
    of ``cell`` mm, holding fewer than :data:`STRAY_SHARE` of the points."""
    if len(cloud) < 30:
        return cloud
    labels = connected_pieces(cloud, cell)
    sizes = np.bincount(labels)
    return cloud[sizes[labels] >= max(STRAY_SHARE * len(cloud), 3)]


def _largest_step(line):
    """The longest step between consecutive points of a centre line, mm."""
    return float(np.linalg.norm(np.diff(line, axis=0), axis=1).max()) if len(line) > 1 else 0.0


def _by_line_point(cloud, line):
    """The index of each point's nearest centre-line point, and per line
    point the indices of the points nearest to it."""
    _, nearest = cKDTree(line).query(cloud)
    order = np.argsort(nearest, kind="stable")
    starts = np.searchsorted(nearest[order], np.arange(len(line) + 1))
    return nearest, [order[a:b] for a, b in zip(starts[:-1], starts[1:])]


def section_radii(cloud, line):
    """Each centre-line point's section radius: the median distance to it of
    the arm's points nearest to it (nan where fewer than 5 are)."""
    nearest, groups = _by_line_point(cloud, line)
    distance = np.linalg.norm(cloud - line[nearest], axis=1)
    return np.array([np.median(distance[g]) if len(g) >= 5 else np.nan for g in groups])


def wrist_section(along, radii, h):
    """Index of the narrowest section between the forearm and the hand: the
    hand is the widest section within :data:`PALM` of the arm's end, the wrist
    the narrowest within :data:`WRIST_SEARCH` before it; None without a hand
    (no section before it narrower than 85 % of it)."""
    seen = np.isfinite(radii)
    if seen.sum() < 6:
        return None
    r = np.interp(along, along[seen], radii[seen])
    r = np.convolve(np.pad(r, 1, mode="edge"), np.ones(3) / 3, mode="valid")
    near_end = np.flatnonzero(along > along[-1] - PALM * h)
    if len(near_end) < 2:
        return None
    palm = near_end[np.argmax(r[near_end])]
    before = np.flatnonzero((along < along[palm]) & (along > along[palm] - WRIST_SEARCH * h))
    if len(before) < 2 or r[before].min() > 0.85 * r[palm]:
        return None
    return int(before[np.argmin(r[before])])


def limb_centre(cloud, line, point, radius, half=15.0):
    """The centre of a limb's section across its centre line at ``point``:
    a circle fit to the points within ``half`` mm of the plane through it
    normal to the line, which centres a limb seen from one side or cut
    against the trunk; ``point`` itself when the fit is not a limb's."""
    k = int(np.argmin(np.linalg.norm(line - point, axis=1)))
    u = line[min(k + 2, len(line) - 1)] - line[max(k - 2, 0)]
    if not np.linalg.norm(u):
        return point
    u = u / np.linalg.norm(u)
    e1 = np.cross(u, [0.0, 1.0, 0.0]) if abs(u[1]) < 0.9 else np.cross(u, [1.0, 0.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(u, e1)
    d = cloud - point
    near = np.abs(d @ u) < half
    if near.sum() < 10:
        return point
    flat = np.column_stack([d[near] @ e1, d[near] @ e2])
    centre, r = circle_centre(flat)
    if not (0.5 * radius <= r <= 2.0 * radius) or np.hypot(*centre) > radius:
        return point
    return point + centre[0] * e1 + centre[1] * e2


def arm_radius(cloud, line):
    """An arm's radius: half its median width across the centre line in the
    front view (x, z), which a single view sees as fully as an all-round
    scan, whichever way the arm points."""
    nearest, groups = _by_line_point(cloud, line)
    direction = np.gradient(line, axis=0)[:, [0, 2]]
    direction /= np.maximum(np.linalg.norm(direction, axis=1, keepdims=True), 1e-9)
    across = np.column_stack([-direction[:, 1], direction[:, 0]])
    offset = ((cloud - line[nearest])[:, [0, 2]] * across[nearest]).sum(axis=1)
    widths = [np.ptp(offset[g]) for g in groups if len(g) >= 10]
    return float(np.median(widths) / 2) if widths else 0.0


def upper_arm_angle(cloud, line, along, side, h):
    """Sine of the upper arm's angle from the vertical, outwards positive,
    or None: the main direction of the arm's centre line from 0.04 to 0.16
    of stature below the arm's top (on the first quarter of stature of the
    line, so a bent forearm does not count)."""
    top = cloud[:, 2].max()
    near = (line[:, 2] < top - 0.04 * h) & (line[:, 2] > top - 0.16 * h) & (along < 0.25 * h)
    if near.sum() < 3:
        return None
    stretch = line[near] - line[near].mean(axis=0)
    u = np.linalg.svd(stretch, full_matrices=False)[2][0]
    return float(side * u[0] * -np.sign(u[2])) if u[2] else None


def shoulder_centre(parts, side, points, upper_arm_sin=None):
    """A shoulder joint centre from the breadth and the top of the shoulder.

    Its lateral place follows the shoulders' breadth just below the acromia
    (:data:`SHOULDER_BAND`); the acromion is the top of the shoulder just
    lateral of it, and the joint lies :data:`SHOULDER_DROP` below that. An
    arm raised further than :data:`SHOULDER_ARM_ANGLE` (``upper_arm_sin``,
    the sine of its angle from the vertical) carries the deltoid outwards,
    so the breadth overstates the joint's distance from the midline: by
    :data:`SHOULDER_RAISED` of stature per unit of sine.
    """
    h = parts.stature
    z = points[:, 2]
    band = points[(z > SHOULDER_BAND[0] * h) & (z < SHOULDER_BAND[1] * h)]
    breadth = _half_breadth(band, side, parts.midline)
    breadth = 0.2 * h if breadth is None else breadth
    raised = _raised(upper_arm_sin)
    lateral = SHOULDER_LATERAL[0] * h + SHOULDER_LATERAL[1] * breadth - SHOULDER_RAISED * raised * h
    top = points[(z > 0.7 * h) & (z < parts.neck)]
    near = np.abs(side * (top[:, 0] - parts.midline) - (lateral + 10.0)) < 10.0
    if not near.any():
        return np.array([parts.midline + side * lateral, np.nan, np.nan])
    acromion = top[near][np.argmax(top[near][:, 2])]
    return np.array([parts.midline + side * lateral, acromion[1], acromion[2] - SHOULDER_DROP * h])


def _raised(upper_arm_sin):
    """How far an arm is raised beyond :data:`SHOULDER_ARM_ANGLE`, in the sine
    of its angle from the vertical (0 when not known)."""
    return 0.0 if upper_arm_sin is None else upper_arm_sin - np.sin(np.radians(SHOULDER_ARM_ANGLE))


def _half_breadth(band, side, midline):
    """How far the band's points reach out from the midline on one side (their
    99th percentile), None with 5 or fewer on that side."""
    outward = side * (band[:, 0] - midline)
    return np.quantile(outward[outward > 0], 0.99) if (outward > 0).sum() > 5 else None


def head_centre(parts):
    """The centre of the sphere through the head's points, offset to the ears
    along the head's axis (:data:`HEAD_DOWN`)."""
    head = parts.head
    if len(head) < 20:
        return np.full(3, np.nan)
    mean = head.mean(axis=0)
    fit = sphere_fit(head)
    h = parts.stature
    centre = mean if fit is None or np.linalg.norm(fit[0] - mean) > 0.1 * h else fit[0]
    if not parts.all_round:
        # a turned head carries the sphere fitted to its face one way and its
        # outline the other: their mean across is the head's middle
        band = head[np.abs(head[:, 2] - centre[2]) < HEAD_OUTLINE_BAND * h]
        if len(band) >= 10:
            centre = centre.copy()
            centre[0] = (centre[0] + _middle_across(band)) / 2
    neck = _neck_section(parts)
    axis = centre - neck.mean(axis=0) if len(neck) >= 10 else np.array([0.0, 0.0, 1.0])
    tilt = np.arctan2(axis[0], axis[2])
    forward = HEAD_FORWARD if parts.all_round else 0.0
    down = HEAD_DOWN * h * np.array([np.sin(tilt), 0.0, np.cos(tilt)])
    return centre - down - [0.0, forward * h, 0.0]


def knee_height(leg, h, all_round=True):
    """A knee joint centre's height from its leg's sections (z, x, y, r rows),
    seen all round or (``all_round`` False) from the front only."""
    z = np.arange(KNEE_BAND[0] - 0.05, KNEE_BAND[1] + 0.05, 0.001) * h
    inside = (z >= KNEE_BAND[0] * h) & (z <= KNEE_BAND[1] * h)
    if leg[0, 0] > z[inside][0] or leg[-1, 0] < z[inside][-1]:
        return KNEE_HEIGHT * h  # the leg's sections do not span the knee
    y = gaussian_filter1d(np.interp(z, leg[:, 0], leg[:, 2]), KNEE_SMOOTH * h / (0.001 * h))
    bend = z[inside][np.argmin(np.gradient(y, z)[inside])]
    weight, lower = (KNEE_BEND_WEIGHT, 0.0) if all_round else SINGLE_VIEW_KNEE
    return (1 - weight) * KNEE_HEIGHT * h + weight * (bend + (KNEE_BEND_BELOW + lower) * h)


def _leg_joint(leg, z, above, back, h):
    """A leg's joint at height ``z``: the median section (x, y, radius) within
    2 % of stature of ``z + above``, moved ``back`` radii backwards."""
    gap = np.abs(leg[:, 0] - (z + above))
    near = gap <= 0.02 * h
    if not near.any():
        near = gap == gap.min()
    x, y, radius = np.median(leg[near, 1:4], axis=0)
    # read higher up, the section of a leg spread sideways lies off the
    # joint: carried down the shank's slope across
    shank = (leg[:, 0] >= z + above - 0.02 * h) & (leg[:, 0] <= SHANK_TOP * h)
    if above > 0 and shank.sum() >= 5:
        x -= np.polyfit(leg[shank, 0], leg[shank, 1], 1)[0] * above
    return np.array([x, y + back * radius, z])


def _at_distance(line, along, origin, distance, start, stop):
    """The first point of a centre line, between path lengths ``start`` and
    ``stop``, ``distance`` mm from ``origin``; its path length; and the length
    of the step of the line it was placed on (0 at a line point, None when no
    point is so far: the last point of the stretch is returned)."""
    stretch = np.flatnonzero((along >= start) & (along <= stop))
    if not len(stretch):
        stretch = np.array([len(line) - 1])
    d = np.linalg.norm(line[stretch] - origin, axis=1)
    beyond = np.flatnonzero(d >= distance)
    if not len(beyond):
        return line[stretch[-1]], along[stretch[-1]], None
    i = beyond[0]
    if i == 0:
        return line[stretch[0]], along[stretch[0]], 0.0
    t = (distance - d[i - 1]) / (d[i] - d[i - 1])
    a, b = stretch[i - 1], stretch[i]
    step = float(np.linalg.norm(line[b] - line[a]))
    return line[a] + t * (line[b] - line[a]), along[a] + t * (along[b] - along[a]), step
