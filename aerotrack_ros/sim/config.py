"""Scenario parameters of the synthetic UAV scene generator and the named presets."""

from __future__ import annotations

from dataclasses import dataclass, replace

from .geo_camera import GEO_PRESETS, GeoCamera

# AeroVIS category order (the paper's dataset): GT category id = 1-based position here = position in QUERY.
CATEGORIES: tuple[str, ...] = ("person", "car", "truck", "bus", "bicycle", "motorcycle", "tricycle", "boat")
QUERY = ", ".join(CATEGORIES)
ROAD_CATEGORIES = ("car", "truck", "bus", "bicycle", "motorcycle", "tricycle")


@dataclass(frozen=True)
class ScenarioConfig:
    """Everything that decides a generated clip; same config (seed included) → same bytes."""

    name: str = "custom"
    seed: int = 0
    frames: int = 300
    width: int = 640
    height: int = 512
    fps: float = 30.0
    start_ns: int = 1_700_000_000_000_000_000
    # world / camera
    world_scale: float = 2.0  # world canvas side / view side
    ppm: float = 5.0  # world (and zoom-1 image) pixels per metre: 5 ≈ 60-70 m altitude
    tilt_deg: float = 25.0  # 0 = nadir; oblique views show object sides and perspective
    pan_px: tuple[float, float] = (1.3, 0.35)  # camera centre motion, world px per frame
    rotation_deg: float = 6.0  # total slow yaw over the clip
    zoom: tuple[float, float] = (1.0, 1.12)  # altitude change: zoom at start, zoom at end
    # scene
    layout: str = "town"  # town | highway (dense, no level crossings)
    lanes_per_direction: int = 1
    lane_density: float = 1.2  # road vehicles per 100 m of lane
    road_mix: tuple[tuple[str, float], ...] = (
        ("car", 0.62), ("truck", 0.1), ("bus", 0.05), ("bicycle", 0.07), ("motorcycle", 0.1), ("tricycle", 0.06))
    people_density: float = 1.5  # persons per 100 m of sidewalk
    boats: int = 2
    parking_rows: int = 0  # rows of parked cars (each row ~ 14 cars)
    trees: int = 18
    roadside_trees: int = 6  # trees overhanging the roads (partial occlusion)
    bridge: bool = False  # overpass over the main road (full occlusion, re-appearance)
    water: bool = True
    noise_sigma: float = 2.0
    stop_prob: float = 0.15  # share of road vehicles that stop for a while (traffic lights, jams)
    geo: GeoCamera | None = None  # a real camera (GPS, attitude, intrinsics) instead of the 2-D camera motion

    def validate(self) -> ScenarioConfig:
        """Return self or raise ValueError naming the offending value."""
        if not (16 <= self.width <= 4096 and 16 <= self.height <= 4096):
            raise ValueError(f"image size {self.width}x{self.height} must be within 16..4096")
        if self.frames < 1:
            raise ValueError(f"frames must be >= 1, got {self.frames}")
        if not self.fps > 0:
            raise ValueError(f"fps must be > 0, got {self.fps}")
        if self.world_scale < 1.2:
            raise ValueError(f"world_scale must be >= 1.2 (camera margin), got {self.world_scale}")
        if not 0.5 <= self.ppm <= 50:
            raise ValueError(f"ppm (pixels per metre) must be within 0.5..50, got {self.ppm}")
        if self.layout not in ("town", "highway"):
            raise ValueError(f"layout must be 'town' or 'highway', got {self.layout!r}")
        for cat, w in self.road_mix:
            if cat not in ROAD_CATEGORIES or w < 0:
                raise ValueError(f"road_mix entry ({cat!r}, {w}) is invalid (categories: {ROAD_CATEGORIES})")
        if not 0 <= self.tilt_deg <= 60:
            raise ValueError(f"tilt_deg must be within 0..60, got {self.tilt_deg}")
        if self.geo is not None:
            self.geo.validate()
        return self

    def with_(self, **changes: object) -> ScenarioConfig:
        """A copy with ``changes`` applied (validated)."""
        return replace(self, **changes).validate()


scenario_presets: dict[str, ScenarioConfig] = {
    "light_pan": ScenarioConfig(name="light_pan", frames=300, lanes_per_direction=2, lane_density=2.6, people_density=1.2, boats=2,
                                trees=16, roadside_trees=5),
    "occlusion": ScenarioConfig(name="occlusion", frames=200, pan_px=(0.6, 0.15), rotation_deg=3.0,
                                zoom=(1.05, 1.0), lanes_per_direction=2, lane_density=2.6, bridge=True, trees=22, roadside_trees=12,
                                people_density=1.5, boats=1, ppm=5.5),
    "dense": ScenarioConfig(name="dense", frames=150, layout="highway", ppm=3.6, tilt_deg=15.0,
                            world_scale=1.6, pan_px=(0.8, 0.2), rotation_deg=3.0, zoom=(1.0, 1.06),
                            lanes_per_direction=3, lane_density=5.5, parking_rows=4, trees=10,
                            roadside_trees=3, boats=0, water=False, people_density=2.0, stop_prob=0.35,
                            road_mix=(("car", 0.7), ("truck", 0.12), ("bus", 0.05), ("motorcycle", 0.08),
                                      ("bicycle", 0.02), ("tricycle", 0.03))),
}

# Geo-referenced scenes (issue 24): light_pan's town seen by a real camera at 100 m, nadir and 30° oblique.
for _name, _cam in GEO_PRESETS.items():
    scenario_presets[f"geo_{_name}"] = scenario_presets["light_pan"].with_(
        name=f"geo_{_name}", frames=150, world_scale=2.4, tilt_deg=_cam.pitch_deg, geo=_cam)

# Scenes that isolate one failure mechanism of a propagating segmenter each (benchmarks/bench_drift.py):
# road vehicles only, no trees, a slow camera, except for the one thing each scene is about.
_MECH = ScenarioConfig(frames=125, lanes_per_direction=2, lane_density=2.2, people_density=0.0, boats=0, water=False,
                       trees=0, roadside_trees=0, pan_px=(0.5, 0.15), rotation_deg=0.0, zoom=(1.0, 1.0), stop_prob=0.0)
mechanism_presets: dict[str, ScenarioConfig] = {
    # objects pass under tree canopies and an overpass (occlusion, re-appearance)
    "mech_occluders": _MECH.with_(name="mech_occluders", trees=10, roadside_trees=30, bridge=True),
    # every vehicle stops once for 1.5-5 s and starts again (the flow under a mask goes to the ground's and back)
    "mech_stopgo": _MECH.with_(name="mech_stopgo", stop_prob=1.0),
    # the image rotates under the objects (camera yaw 90 degrees over the clip) on the town's curved roads
    "mech_turning": _MECH.with_(name="mech_turning", rotation_deg=90.0),
    # altitude change: everything grows by 1.7x over the clip
    "mech_zoom": _MECH.with_(name="mech_zoom", zoom=(1.0, 1.7)),
    # fast camera pan: ~6 px per frame of global motion
    "mech_fastpan": _MECH.with_(name="mech_fastpan", world_scale=2.6, pan_px=(5.5, 1.8)),
    # dense traffic: three lanes per direction, jams, touching vehicles
    "mech_dense": _MECH.with_(name="mech_dense", layout="highway", lanes_per_direction=3, lane_density=7.0,
                              stop_prob=0.5, ppm=4.0),
}
scenario_presets.update(mechanism_presets)
