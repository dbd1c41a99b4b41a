"""``--set key=value`` overrides of a scenario (harness/runs/scenarios.py ``Scenario.with_sets``): reading a
value as TOML, splitting a key, and applying it to the scenario's raw table."""
from __future__ import annotations

import copy
import tomllib
from typing import Any

from harness.engine.errors import did_you_mean

from .scenario_format import INSTANCES, SCALAR_FIELDS, VARIANT_SCALARS, ScenarioError

__all__ = ["parse_value", "parse_set", "split_key", "apply_set", "mentions", "merge"]


def parse_value(text: str) -> Any:
    """A ``--set`` value: a TOML value (``2``, ``1e-3``, ``[1, 2]``, ``true``, ``"x"``), else the text."""
    text = text.strip()
    if not text:
        raise ScenarioError("empty value")
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        pass
    if text.startswith("[") or text.startswith("{") or text.startswith('"') or text.startswith("'"):
        raise ScenarioError(f"value {text!r} is not a valid TOML value")
    return text


def parse_set(text: str) -> tuple[str, Any]:
    """``"key=value"`` -> (key, parsed value); ScenarioError naming it if it is not of that form."""
    if not isinstance(text, str) or "=" not in text:
        raise ScenarioError(f"--set {text}: expected KEY=VALUE")
    key, value = text.split("=", 1)
    key = key.strip()
    if not key:
        raise ScenarioError(f"--set {text}: empty key")
    try:
        return key, parse_value(value)
    except ScenarioError as exc:
        raise ScenarioError(f"--set {text}: {exc}") from None


def split_key(key: str) -> list[str]:
    """``controller.Kp[1]`` -> ["controller", "Kp[1]"]; dots inside brackets are kept."""
    parts, cur, depth = [], "", 0
    for ch in key:
        if ch == "[":
            depth += 1
        elif ch == "]":
            depth -= 1
        if ch == "." and depth == 0:
            parts.append(cur)
            cur = ""
        else:
            cur += ch
    parts.append(cur)
    if any(not p for p in parts):
        raise ScenarioError(f"key {key!r} has an empty part")
    return parts


def apply_set(raw: dict, key: str, value: Any) -> None:
    parts = split_key(key)
    head = parts[0]
    if head == "name":
        raise ScenarioError("the name of a scenario cannot be changed")
    if head in SCALAR_FIELDS and len(parts) == 1:
        raw[head] = value
        return
    if head == "disconnect" and len(parts) == 1:
        raw["disconnect"] = value if isinstance(value, list) else [v for v in str(value).split(",") if v]
        return
    if head == "variants":
        variants = raw.get("variants") or []
        names = [v.get("name") for v in variants if isinstance(v, dict)]
        if len(parts) == 1:  # select variants
            wanted = value if isinstance(value, list) else [v.strip() for v in str(value).split(",") if v.strip()]
            unknown = [w for w in wanted if w not in names]
            if not names:
                raise ScenarioError("the scenario has no variants")
            if unknown or not wanted:
                raise ScenarioError(f"unknown variant {unknown[0] if unknown else ''!r}; variants: {', '.join(names)}")
            raw["variants"] = [v for v in variants if v.get("name") in wanted]
            return
        name = parts[1]
        if name not in names:
            raise ScenarioError(f"unknown variant {name!r}; variants: {', '.join(names) or '(none)'}")
        target = next(v for v in variants if v.get("name") == name)
        if len(parts) < 3:
            raise ScenarioError(f"variants.{name}: give a field, e.g. variants.{name}.controller.Kp=...")
        apply_set_to(target, parts[2:], value, variant=True)
        return
    apply_set_to(raw, parts, value, variant=False)


def apply_set_to(raw: dict, parts: list[str], value: Any, variant: bool) -> None:
    head = parts[0]
    scalars = VARIANT_SCALARS if variant else SCALAR_FIELDS
    if head in scalars and len(parts) == 1:
        raw[head] = value
        return
    if head in INSTANCES:
        parts = ["parameters"] + parts
        head = "parameters"
    tables = {"parameters": 3, "initial": 2, "disturbance": 2}
    if not variant:
        tables.update({"preset": 2, "bounds": 2})
    if head in tables:
        if len(parts) != tables[head]:
            form = {"parameters": "INSTANCE.PARAMETER"}.get(head, f"{head}.KEY")
            raise ScenarioError(f"key {'.'.join(parts)!r}: expected {form}")
        table = raw.setdefault(head, {})
        if not isinstance(table, dict):
            raise ScenarioError(f"[{head}] is not a table")
        if head == "parameters":
            inst = table.setdefault(parts[1], {})
            if not isinstance(inst, dict):
                raise ScenarioError(f"[parameters.{parts[1]}] is not a table")
            inst[parts[2]] = value
        else:
            table[parts[1]] = value
        return
    pool = list(scalars) + list(tables) + list(INSTANCES) + ([] if variant else ["variants", "disconnect"])
    raise ScenarioError(f"unknown key {'.'.join(parts)!r}{did_you_mean(head, pool)}; keys: fields "
                        f"({', '.join(scalars)}), INSTANCE.PARAMETER with INSTANCE one of {', '.join(INSTANCES)}, "
                        f"or {', '.join(t + '.KEY' for t in tables if t != 'parameters')}"
                        + ("" if variant else ", variants=NAMES, variants.NAME.KEY"))


def mentions(message: str, key: str) -> bool:
    parts = split_key(key) if key else [key]
    names = {key, parts[-1], parts[0]} - {"parameters", "variants"}
    return any(n and n in message for n in names)


def merge(base: Any, over: Any) -> Any:
    if isinstance(base, dict) and isinstance(over, dict):
        out = copy.deepcopy(base)
        for k, v in over.items():
            out[k] = merge(out.get(k), v) if k in out else copy.deepcopy(v)
        return out
    return copy.deepcopy(over)


