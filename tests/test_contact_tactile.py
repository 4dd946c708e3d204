"""contact.tactile: contacts on the forearm's 6 × 10 skin — watershed regions of the taxel image and their eq. 7
centroids, checked on images built here from the skin's own physical model (the plant's Gaussian force shares)."""
from __future__ import annotations

import math
import random
import time

import numpy as np
import pytest

from contact.tactile import SkinGeometry, TactileContact, find_contacts

# The skin as the plant lays it out (README, "Arm"; D-arm-5), written out here rather than taken from the module.
COLUMNS, ROWS = 6, 10
PITCH_AROUND, PITCH_ALONG, FIRST_ALONG, RADIUS = 0.0215, 0.022, 0.05, 0.03
SPREAD = 0.010                      # σ of a contact's force profile over the surface [m]
FLOOR = 0.1                         # the module's default noise floor [N]
COUNTS_PER_NEWTON, NOISE, SATURATION = 25.5, 0.0196, 10.0
TOLERANCE = 0.002                   # the requirement on the centroid [m]


def column_arc(column: int) -> float:
    return (column - (COLUMNS - 1) / 2) * PITCH_AROUND


def row_along(row: int) -> float:
    return FIRST_ALONG + PITCH_ALONG * row


def index(column: int, row: int) -> int:
    return ROWS * column + row


def profile(distance: float) -> float:
    return math.exp(-distance * distance / (2.0 * SPREAD * SPREAD))


def skin_image(*contacts: tuple[float, float, float]) -> list[float]:
    """The ideal taxel forces [N] of contacts (force, arc, along): each taxel's share F·w/Σw, with Σw over the grid
    continued 50 pitches beyond the skin on every side (the Gaussian is separable, so Σw is a product of sums)."""
    image = [0.0] * (COLUMNS * ROWS)
    for force, arc, along in contacts:
        total = (sum(profile(column_arc(a) - arc) for a in range(-50, COLUMNS + 50))
                 * sum(profile(row_along(b) - along) for b in range(-50, ROWS + 50)))
        for column in range(COLUMNS):
            for row in range(ROWS):
                share = profile(column_arc(column) - arc) * profile(row_along(row) - along)
                image[index(column, row)] += force * share / total
    return image


def sensed(image: list[float], generator: np.random.Generator) -> np.ndarray:
    """The taxel channel's sensor model: analog noise of half a count, the 8-bit converter at 25.5 counts/N (the
    reading lands on its 1/25.5 N steps), clamped at 0 and at 10 N."""
    noisy = np.asarray(image) + generator.normal(0.0, NOISE, len(image))
    return np.clip(np.rint(noisy * COUNTS_PER_NEWTON), 0.0, SATURATION * COUNTS_PER_NEWTON) / COUNTS_PER_NEWTON


def inside_skin(generator: random.Random) -> tuple[float, float]:
    """A random contact point at least half a pitch inside the outermost taxels' centres (every neighbour exists)."""
    return (generator.uniform(column_arc(0) + PITCH_AROUND / 2, column_arc(COLUMNS - 1) - PITCH_AROUND / 2),
            generator.uniform(row_along(0) + PITCH_ALONG / 2, row_along(ROWS - 1) - PITCH_ALONG / 2))


def assert_located(contact: TactileContact, arc: float, along: float, tolerance: float = TOLERANCE) -> None:
    assert abs(contact.arc - arc) <= tolerance and abs(contact.along - along) <= tolerance, \
        f"centroid ({contact.arc:.4f}, {contact.along:.4f}) m, contact at ({arc:.4f}, {along:.4f}) m"


def shares_above_floor(image: list[float]) -> float:
    return sum(value for value in image if value > FLOOR)


def mirrored_around(image) -> list[float]:
    return [image[index(COLUMNS - 1 - column, row)] for column in range(COLUMNS) for row in range(ROWS)]


def mirrored_along(image) -> list[float]:
    return [image[index(column, ROWS - 1 - row)] for column in range(COLUMNS) for row in range(ROWS)]


def taxel_number(column: int, row: int) -> int:
    return index(column, row) + 1


def column_row(number: int) -> tuple[int, int]:
    return divmod(number - 1, ROWS)


# --- one contact: where and how much ----------------------------------------------------------------------------------
def test_a_contact_on_a_taxel_is_found_at_that_taxel():
    image = skin_image((4.0, column_arc(1), row_along(6)))
    (contact,) = find_contacts(image)
    # the taxels on either side of it are mirror images, so the centroid is the taxel itself, not just within 2 mm
    assert contact.arc == pytest.approx(column_arc(1), abs=1e-9)
    assert contact.along == pytest.approx(row_along(6), abs=1e-9)
    assert contact.peak == max(image) and taxel_number(1, 6) in contact.taxels
    assert set(contact.taxels) == {taxel_number(1, 6), taxel_number(0, 6), taxel_number(2, 6),
                                   taxel_number(1, 5), taxel_number(1, 7)}    # the diagonals fall below the floor
    assert contact.force == pytest.approx(shares_above_floor(image), rel=1e-12)
    assert contact.force == pytest.approx(4.0, rel=0.03)


def test_a_contact_midway_between_taxels_in_both_directions_is_found_midway():
    arc, along = (column_arc(3) + column_arc(4)) / 2, (row_along(2) + row_along(3)) / 2
    image = skin_image((3.0, arc, along))
    (contact,) = find_contacts(image)
    assert contact.arc == pytest.approx(arc, abs=1e-9) and contact.along == pytest.approx(along, abs=1e-9)
    assert set(contact.taxels) == {taxel_number(c, r) for c in (3, 4) for r in (2, 3)}
    assert contact.force == pytest.approx(3.0, rel=0.03)


def test_random_contacts_inside_the_skin_are_located_to_2_mm():
    generator = random.Random(20261224)
    for _ in range(80):
        force, (arc, along) = generator.uniform(2.0, 8.0), inside_skin(generator)
        image = skin_image((force, arc, along))
        (contact,) = find_contacts(image)
        assert_located(contact, arc, along)
        # the region holds every share above the floor and nothing else: what it misses is the profile's tail
        assert contact.force == pytest.approx(shares_above_floor(image), rel=1e-12)


def test_a_firm_contact_inside_the_skin_shares_out_all_but_a_few_percent_of_its_force():
    generator = random.Random(7)
    for _ in range(40):
        arc, along = inside_skin(generator)
        (contact,) = find_contacts(skin_image((8.0, arc, along)))
        assert contact.force == pytest.approx(8.0, rel=0.04)      # the rest is the tail below the 0.1 N floor


def test_through_the_8_bit_sensor_a_contact_of_5_to_8_n_is_located_to_2_mm():
    places, generator = random.Random(11), np.random.default_rng(11)
    for _ in range(300):
        force, (arc, along) = places.uniform(5.0, 8.0), inside_skin(places)
        contacts = find_contacts(sensed(skin_image((force, arc, along)), generator))
        assert_located(contacts[0], arc, along)
        assert all(other.force < 0.2 for other in contacts[1:])   # at most a lone noise count above the floor


def test_through_the_8_bit_sensor_a_contact_of_2_to_8_n_is_located_to_2_mm_almost_always():
    # At 2 N a neighbour taxel carries ~0.15 N, four counts, so a count of noise moves the centroid by ~1 mm; over
    # many frames about 1 in 200 at 2 N lands past 2 mm (none past 3 mm) and none at 5 N or more.
    places, generator = random.Random(12), np.random.default_rng(12)
    errors = []
    for _ in range(500):
        force, (arc, along) = places.uniform(2.0, 8.0), inside_skin(places)
        contact = find_contacts(sensed(skin_image((force, arc, along)), generator))[0]
        errors.append(max(abs(contact.arc - arc), abs(contact.along - along)))
    assert sum(error <= TOLERANCE for error in errors) >= 0.98 * len(errors)
    assert max(errors) <= 0.0035


# --- several contacts ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("apart", [0.06, 0.07, 0.08])
@pytest.mark.parametrize("noisy", [False, True])
def test_two_contacts_apart_along_the_forearm_are_two_regions(apart, noisy):
    strong, weak = (5.0, 0.004, 0.09), (3.0, -0.006, 0.09 + apart)
    image = skin_image(weak, strong)
    contacts = find_contacts(sensed(image, np.random.default_rng(3)) if noisy else image)
    assert len(contacts) == 2
    assert contacts[0].force > contacts[1].force
    assert_located(contacts[0], strong[1], strong[2])
    assert_located(contacts[1], weak[1], weak[2])
    assert not set(contacts[0].taxels) & set(contacts[1].taxels)


def test_two_contacts_apart_around_the_forearm_are_two_regions():
    strong, weak = (6.0, 0.029, 0.12), (4.0, -0.031, 0.12)
    contacts = find_contacts(skin_image(weak, strong))
    assert [round(c.force) for c in contacts] == [6, 4]
    assert_located(contacts[0], strong[1], strong[2])
    assert_located(contacts[1], weak[1], weak[2])
    assert contacts[0].angle > 0.0 > contacts[1].angle


def test_overlapping_contacts_split_at_the_saddle():
    strong, weak = (5.0, 0.003, 0.112), (3.0, -0.002, 0.153)
    image = skin_image(strong, weak)
    saddle = 0.138                                          # row 4, between the two peaks on rows 3 and 5
    assert image[index(2, 4)] > FLOOR and image[index(3, 4)] > FLOOR        # the premise: no gap between them
    contacts = find_contacts(image)
    assert len(contacts) == 2
    first, second = contacts
    assert first.along < saddle < second.along
    assert first.along == pytest.approx(strong[2], abs=0.005) and second.along == pytest.approx(weak[2], abs=0.008)
    assert all(column_row(n)[1] <= 4 for n in first.taxels) and all(column_row(n)[1] >= 5 for n in second.taxels)
    # the saddle taxels drain into the stronger contact: their greatest neighbour is on its side
    assert {taxel_number(2, 4), taxel_number(3, 4)} <= set(first.taxels)
    wet = {k + 1 for k, value in enumerate(image) if value > FLOOR}
    assert set(first.taxels) | set(second.taxels) == wet and not set(first.taxels) & set(second.taxels)


def test_a_plateau_maximum_is_one_contact():
    image = [0.0] * 60
    for (column, row), value in {(2, 4): 2.0, (3, 4): 2.0, (2, 3): 0.5, (3, 3): 0.5, (2, 5): 0.4, (3, 5): 0.4,
                                 (1, 4): 0.3, (4, 4): 0.3}.items():
        image[index(column, row)] = value
    (contact,) = find_contacts(image)
    assert contact.arc == pytest.approx(0.0, abs=1e-12)       # midway between columns 2 and 3
    assert contact.peak == 2.0 and contact.force == pytest.approx(6.4)


def test_a_contact_midway_between_two_taxels_through_the_sensor_is_one_contact():
    arc = (column_arc(1) + column_arc(2)) / 2
    image = sensed(skin_image((4.0, arc, row_along(5))), np.random.default_rng(5))
    contacts = find_contacts(image)
    assert len(contacts) == 1
    assert_located(contacts[0], arc, row_along(5))


def test_a_flat_shoulder_on_a_flank_is_not_a_contact_of_its_own():
    # rows 5 and 6 are equal; row 6 is ≥ all its neighbours, but its plateau has a greater neighbour (row 4)
    image = [0.0] * 60
    for row, value in {3: 0.4, 4: 3.0, 5: 1.0, 6: 1.0, 7: 0.2}.items():
        image[index(2, row)] = value
    (contact,) = find_contacts(image)
    assert set(contact.taxels) == {taxel_number(2, row) for row in range(3, 8)}


@pytest.mark.parametrize("rows, first_rows", [
    ({1: 4.0, 2: 1.0, 3: 0.5, 4: 1.5, 5: 3.0}, {1, 2}),       # the saddle joins its greater neighbour (row 4)
    ({1: 3.0, 2: 1.0, 3: 0.5, 4: 1.0, 5: 4.0}, {1, 2}),       # equal neighbours: the higher seed (row 5)
    ({1: 3.0, 2: 1.0, 3: 0.5, 4: 1.0, 5: 3.0}, {1, 2, 3}),    # equal seeds too: the lower taxel index (row 2)
])
def test_a_saddle_taxel_goes_by_the_documented_tie_rule(rows, first_rows):
    image = [0.0] * 60
    for row, value in rows.items():
        image[index(2, row)] = value
    contacts = find_contacts(image)
    assert len(contacts) == 2
    holding_row_1 = next(c for c in contacts if taxel_number(2, 1) in c.taxels)
    assert {column_row(n)[1] for n in holding_row_1.taxels} == first_rows


def test_a_plateau_between_two_contacts_fills_from_its_rim_whatever_the_scan_direction():
    # rows 1..5 are one flat stretch between peaks on rows 0 and 6: each side takes the rows nearer its peak, and
    # the middle row, equally near both, goes to the higher seed; read the skin the other way round, the same split
    image = [0.0] * 60
    for row, value in {0: 4.0, 1: 1.0, 2: 1.0, 3: 1.0, 4: 1.0, 5: 1.0, 6: 3.0}.items():
        image[index(2, row)] = value
    for frame, rows_of in ((image, lambda r: r), (mirrored_along(image), lambda r: ROWS - 1 - r)):
        strong, weak = find_contacts(frame)
        assert {rows_of(column_row(n)[1]) for n in strong.taxels} == {0, 1, 2, 3}
        assert {rows_of(column_row(n)[1]) for n in weak.taxels} == {4, 5, 6}


def test_the_skin_does_not_wrap_around():
    image = [0.0] * 60
    image[index(0, 4)], image[index(COLUMNS - 1, 4)] = 2.0, 1.0      # the first and last columns, side by side
    contacts = find_contacts(image)
    assert [c.taxels for c in contacts] == [(taxel_number(0, 4),), (taxel_number(COLUMNS - 1, 4),)]


# --- the forearm frame -----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("arc, along", [(0.0, 0.05), (0.04, 0.2), (-0.05375, 0.248), (0.012, 0.1)])
def test_the_surface_point_and_normal_in_the_forearm_frame(arc, along):
    angle = arc / RADIUS
    point, normal = SkinGeometry().point(arc, along), SkinGeometry().normal(arc)
    assert point == pytest.approx((RADIUS * math.cos(angle), -along, RADIUS * math.sin(angle)), abs=1e-15)
    assert math.hypot(*normal) == pytest.approx(1.0, abs=1e-15)
    assert sum(n * p for n, p in zip(normal, point)) == pytest.approx(RADIUS, abs=1e-15)


@pytest.mark.parametrize("column, row", [(0, 0), (5, 9), (2, 7)])
def test_a_contact_reports_its_centroid_in_the_forearm_frame(column, row):
    image = [0.0] * 60
    image[index(column, row)] = 1.5
    (contact,) = find_contacts(image)
    arc, along = column_arc(column), row_along(row)
    assert (contact.arc, contact.along) == pytest.approx((arc, along), abs=1e-15)
    assert contact.angle == pytest.approx(arc / RADIUS, abs=1e-15)
    angle = arc / RADIUS
    assert contact.point == pytest.approx((RADIUS * math.cos(angle), -along, RADIUS * math.sin(angle)), abs=1e-15)
    assert contact.normal == pytest.approx((math.cos(angle), 0.0, math.sin(angle)), abs=1e-15)
    assert contact.taxels == (taxel_number(column, row),)


# --- refusals and empties --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("image", [[0.0] * 60, [0.09] * 60, [FLOOR] * 60], ids=["zero", "below", "at-floor"])
def test_an_image_without_force_above_the_floor_has_no_contacts(image):
    assert find_contacts(image) == ()


@pytest.mark.parametrize("length", [0, 59, 61])
def test_a_frame_of_the_wrong_length_is_refused(length):
    with pytest.raises(ValueError, match=rf"^find_contacts: {length} readings.* 60 taxels$"):
        find_contacts([0.0] * length)


def test_a_nan_reading_is_refused_and_named():
    image = skin_image((4.0, 0.0, 0.1))
    image[16] = math.nan
    with pytest.raises(ValueError, match=r"taxel 17 reads nan") as raised:
        find_contacts(image)
    assert "\n" not in str(raised.value)


def test_a_negative_floor_and_a_skin_that_would_wrap_are_refused():
    with pytest.raises(ValueError, match="floor"):
        find_contacts([0.0] * 60, floor=-0.1)
    with pytest.raises(ValueError, match="wrap"):
        SkinGeometry(columns=12, pitch_around=0.0215)


def test_another_geometry_reads_its_own_frame_length():
    small = SkinGeometry(columns=3, rows=4)
    image = [0.0] * 12
    image[4 * 2 + 1] = 2.0                     # column 2 (of 0..2), row 1
    (contact,) = find_contacts(image, small)
    assert (contact.arc, contact.along) == pytest.approx((0.0215, 0.072))
    with pytest.raises(ValueError, match="3 × 4 skin has 12 taxels"):
        find_contacts([0.0] * 60, small)


# --- determinism and independence from the scan order ----------------------------------------------------------------
def three_contacts() -> list[float]:
    return skin_image((5.0, 0.003, 0.112), (3.0, -0.002, 0.153), (2.5, 0.041, 0.215))


def test_the_same_frame_gives_the_same_contacts():
    image = sensed(three_contacts(), np.random.default_rng(9))
    assert find_contacts(image) == find_contacts(list(image))
    assert len(find_contacts(image)) == 3


def test_mirroring_the_skin_around_mirrors_the_contacts():
    image = three_contacts()
    direct, mirrored = find_contacts(image), find_contacts(mirrored_around(image))
    assert len(direct) == len(mirrored) == 3
    for one, other in zip(direct, mirrored):
        assert other.arc == pytest.approx(-one.arc, abs=1e-12) and other.along == pytest.approx(one.along, abs=1e-12)
        assert other.force == pytest.approx(one.force, rel=1e-12)
        assert {column_row(n) for n in other.taxels} == {(COLUMNS - 1 - c, r) for c, r in map(column_row, one.taxels)}


def test_mirroring_the_skin_along_mirrors_the_contacts():
    image = three_contacts()
    direct, mirrored = find_contacts(image), find_contacts(mirrored_along(image))
    assert len(direct) == len(mirrored) == 3
    span = row_along(0) + row_along(ROWS - 1)
    for one, other in zip(direct, mirrored):
        assert other.along == pytest.approx(span - one.along, abs=1e-12)
        assert other.arc == pytest.approx(one.arc, abs=1e-12)
        assert {column_row(n) for n in other.taxels} == {(c, ROWS - 1 - r) for c, r in map(column_row, one.taxels)}


def test_a_frame_takes_well_under_the_skins_10_ms_period():
    image = list(sensed(three_contacts(), np.random.default_rng(4)))
    start = time.perf_counter()
    for _ in range(200):
        find_contacts(image)
    assert (time.perf_counter() - start) / 200 < 0.002
