"""The strict schema of a design-sweep study config (see docs/study-config.md).

Unknown or misspelled keys, wrong types, missing required keys and impossible values raise
ConfigError naming the file and `section.key`. `resolve` returns the config with every default
filled in (what summary.json records and `config_hash` hashes).
"""

from __future__ import annotations

from pathlib import Path

from ..errors import ConfigError
from ..objectives import VERIFY_OBJECTIVES
from ..task_config import TASK_OBJECTIVES, task_keys
from ..task_config import check as check_task
from .keys import COMMON, LINEAR, NUM, REQUIRED, ROTARY, Key
from .stage_keys import REFINE_KEYS, load_keys, sensor_keys, verify_keys


def schema(actuator: str) -> dict[str, dict[str, Key]]:
    """The full schema for a linear or rotary study."""
    out = {k: dict(v) for k, v in COMMON.items()}
    for section, keys in (LINEAR if actuator == "linear" else ROTARY).items():
        out.setdefault(section, {}).update(keys)
    out["verify"] = verify_keys(actuator == "rotary")
    out["sensor"] = sensor_keys(actuator == "rotary")
    out["load"] = load_keys(actuator == "rotary")
    out["refine"] = dict(REFINE_KEYS)
    out["task"] = task_keys(Key, REQUIRED, NUM)
    return out


def _type_ok(value, types: tuple[type, ...]) -> bool:
    if isinstance(value, bool) and bool not in types:
        return False
    return isinstance(value, types)


def resolve(config: dict, path: Path) -> dict:
    """Validate `config` against the schema; return it with every default filled in."""
    if not isinstance(config.get("study"), dict):
        raise ConfigError(f"{path}: missing section [study]")
    actuator = config["study"].get("actuator", "linear")
    if actuator not in ("linear", "rotary"):
        raise ConfigError(f"{path}: study.actuator must be 'linear' or 'rotary', "
                          f"got {actuator!r}")
    spec = schema(actuator)
    unknown = [s for s in config if s not in spec]
    if unknown:
        raise ConfigError(f"{path}: unknown section(s) [{'], ['.join(unknown)}]; expected "
                          f"{', '.join(spec)}")
    out: dict[str, dict] = {}
    for section, keys in spec.items():
        if section == "task" and section not in config:
            continue  # optional section: absent from the resolved config when not given
        given = config.get(section, {})
        if not isinstance(given, dict):
            raise ConfigError(f"{path}: [{section}] must be a table")
        bad = [k for k in given if k not in keys]
        if bad:
            raise ConfigError(f"{path}: unknown key(s) {', '.join(f'{section}.{k}' for k in bad)}"
                              f"; [{section}] accepts {', '.join(keys)}")
        out[section] = {}
        for key, k in keys.items():
            where = f"{path}: {section}.{key}"
            if key not in given:
                if k.default is REQUIRED:
                    raise ConfigError(f"{where} is required ({k.expected}; {k.doc})")
                out[section][key] = k.default
                continue
            value = given[key]
            if not _type_ok(value, k.types):
                raise ConfigError(f"{where} must be {k.expected}, got {value!r}")
            if isinstance(value, int) and not isinstance(value, bool) and float in k.types:
                value = float(value)
            if k.check is not None and not k.check(value):
                raise ConfigError(f"{where} must be {k.expected}, got {value!r}")
            out[section][key] = value
    if out["verify"]["enabled"] is None:
        out["verify"]["enabled"] = "verify" in config
    _cross_checks(out, path, actuator)
    _sensor_checks(out, config, path, actuator)
    _load_checks(out, config, path, actuator)
    return out


def _load_checks(c: dict, config: dict, path: Path, actuator: str) -> None:
    c["load"]["present"] = "load" in config
    if not c["load"]["present"]:
        return
    m, k = ("kg_m2", "N_m_per_rad") if actuator == "rotary" else ("kg", "N_per_m")
    ld = c["load"]
    for key in (f"mass_min_{m}", f"mass_max_{m}"):
        if ld[key] is None:
            raise ConfigError(f"{path}: load.{key} is required in [load] (a positive number)")
    if ld[f"mass_min_{m}"] > ld[f"mass_max_{m}"]:
        raise ConfigError(f"{path}: load.mass_min_{m} exceeds load.mass_max_{m}")
    if ld[f"stiffness_min_{k}"] > ld[f"stiffness_max_{k}"]:
        raise ConfigError(f"{path}: load.stiffness_min_{k} exceeds load.stiffness_max_{k}")
    if not c["verify"]["enabled"]:
        raise ConfigError(f"{path}: [load] is checked by the time-domain stage: add [verify]")


def _cross_checks(c: dict, path: Path, actuator: str) -> None:
    sp = c["spring"]
    unit = "N_per_m" if actuator == "linear" else "N_m_per_rad"
    if sp["kind"] not in ("fixed", "helical_compression", "torsion_bar") and (
            sp["modulus_GPa"] is None or sp["allowable_stress_MPa"] is None):
        raise ConfigError(f"{path}: spring.kind = {sp['kind']!r} needs spring.modulus_GPa and "
                          "spring.allowable_stress_MPa (no default material for bending)")
    if actuator == "linear":
        t = c["transmission"]
        if (t["leads_mm"] is None) == (t["ballscrews"] is None):
            raise ConfigError(f"{path}: give exactly one of transmission.leads_mm and "
                              "transmission.ballscrews")
        if t["leads_mm"] is not None and t["screw_diameter_mm"] is None:
            raise ConfigError(f"{path}: transmission.screw_diameter_mm is required with "
                              "transmission.leads_mm")
        r = c["requirements"]
        if r["life_h"] > 0 and r["average_speed_m_per_s"] <= 0:
            raise ConfigError(f"{path}: requirements.life_h needs "
                              "requirements.average_speed_m_per_s > 0")
    if sp[f"k_s_min_{unit}"] > sp[f"k_s_max_{unit}"]:
        raise ConfigError(f"{path}: spring.k_s_min_{unit} exceeds spring.k_s_max_{unit}")
    g = c["gains"]
    if g["mode"] == "targets":
        for key in ("omega_c_hz", "zeta_c"):
            if g[key] is None:
                raise ConfigError(f"{path}: gains.{key} is required when gains.mode = 'targets'")
        for key in ("K_p", "K_d_s"):
            if g[key] is not None:
                raise ConfigError(f"{path}: gains.{key} applies only to gains.mode = 'grid'")
    else:
        for key in ("K_p", "K_d_s"):
            if g[key] is None:
                raise ConfigError(f"{path}: gains.{key} is required when gains.mode = 'grid'")
        for key in ("omega_c_hz", "zeta_c"):
            if g[key] is not None:
                raise ConfigError(f"{path}: gains.{key} applies only to gains.mode = 'targets'")
        if any(v <= -1 for v in g["K_p"]):
            raise ConfigError(f"{path}: gains.K_p values must exceed -1 (Omega = sqrt(K_p+1))")
    r = c["requirements"]
    if r["zeta_c_min"] > r["zeta_c_max"]:
        raise ConfigError(f"{path}: requirements.zeta_c_min exceeds requirements.zeta_c_max")
    v = c["verify"]
    if v["enabled"]:
        for name in v["objectives"]:
            scenario = VERIFY_OBJECTIVES[name][3]
            if scenario not in v["scenarios"]:
                raise ConfigError(f"{path}: verify.objectives names {name}, which needs the "
                                  f"'{scenario}' scenario in verify.scenarios")
        if v["objectives"] and c["refine"]["enabled"]:
            raise ConfigError(f"{path}: verify.objectives cannot be combined with "
                              f"refine.enabled = true: refined designs are merged on "
                              f"objectives.names only, which would drop the designs a "
                              f"rollout objective keeps")
        total = len(c["objectives"]["names"]) + len(v["objectives"])
        if total > 4:
            raise ConfigError(f"{path}: objectives.names and verify.objectives hold {total} "
                              f"objectives together; at most 4")
    if "task" in c:
        check_task(c, path)
    needs_task = [n for n in c["objectives"]["names"] if n in TASK_OBJECTIVES]
    if needs_task and "task" not in c:
        raise ConfigError(f"{path}: objective(s) {', '.join(needs_task)} need a [task] section")


def _sensor_checks(c: dict, config: dict, path: Path, actuator: str) -> None:
    """[sensor] present: its kind's keys only, and the per-stage sensor keys left unset."""
    c["sensor"]["present"] = "sensor" in config
    rotary = actuator == "rotary"
    f, x = ("N_m", "deg") if rotary else ("N", "mm")
    if "dynamic_range" in c["objectives"]["names"]:
        sn = c["sensor"]
        key, value = ((f"requirements.sensor_resolution_{x}",
                       c["requirements"][f"sensor_resolution_{x}"]) if not sn["present"] else
                      (f"sensor.resolution_{x}", sn[f"resolution_{x}"])
                      if sn["kind"] == "deflection" else
                      (f"sensor.force_resolution_{f}", sn[f"force_resolution_{f}"]))
        if value <= 0:
            raise ConfigError(f"{path}: objective dynamic_range needs {key} > 0")
    if not c["sensor"]["present"]:
        return
    given = config["sensor"]
    other = ((f"force_resolution_{f}", f"force_noise_std_{f}")
             if c["sensor"]["kind"] == "deflection" else (f"resolution_{x}", f"noise_std_{x}"))
    for key in other:
        if key in given:
            raise ConfigError(f"{path}: sensor.{key} does not apply to sensor.kind = "
                              f"'{c['sensor']['kind']}'")
    res = f"sensor_resolution_{x}"
    clash = [f"requirements.{res}"] if res in config.get("requirements", {}) else []
    clash += [f"verify.{k}" for k in (f"quantization_{f}", f"noise_std_{f}")
              if k in config.get("verify", {})]
    if clash:
        raise ConfigError(f"{path}: {clash[0]} is set by [sensor] (one sensor for every "
                          "stage): remove it, or remove [sensor]")

