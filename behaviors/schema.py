"""A JSON Schema of the mission format, generated from the registry (for editors)."""

from __future__ import annotations

from .mission import EXPECT_KEYS
from .registry import REQUIRED, Registry, RobotDefault

_TYPES: dict[str, dict] = {
    "float": {"type": ["number", "string"]},
    "int": {"type": ["integer", "string"]},
    "bool": {"type": ["boolean", "string"]},
    "str": {"type": "string"},
    "key": {"type": "string", "pattern": "^/"},
    "path": {"type": ["string", "null"]},
    "dict": {"type": "object"},
    "list": {"type": "array"},
    "any": {},
    "pose": {"oneOf": [{"type": "string"}, {"type": "array", "items": {"type": "number"}, "minItems": 2,
                                              "maxItems": 3}]},
}
_TYPES["poses"] = {"type": ["array", "string"], "items": _TYPES["pose"]}


def mission_schema(registry: Registry | None = None) -> dict:
    """The JSON Schema (draft 2020-12) of a mission file. `$name` strings pass any typed slot."""
    registry = registry or Registry.default()
    node_ref = {"$ref": "#/$defs/node"}
    variants = []
    for name, spec in sorted(registry.nodes.items()):
        props = {"name": {"type": "string"}, "remap": {"type": "object", "additionalProperties": {"type": "string"}}}
        required = []
        for p in spec.params:
            prop = dict(_TYPES[p.type])
            prop["description"] = (p.doc + (f" [{p.unit}]" if p.unit else "")).strip()
            if p.choices:                # one of the choices, or a $parameter that holds one
                prop = {"anyOf": [{"enum": list(p.choices)}, {"type": "string", "pattern": r"^\$"}],
                        "description": prop["description"]}
            if isinstance(p.default, RobotDefault):      # the robot's: no fixed number
                prop["description"] += f" (default: {p.default})"
            elif p.default is not REQUIRED:
                prop["default"] = p.default
            else:
                required.append(p.name)
            props[p.name] = prop
        if spec.kind == "composite":
            props["children"] = {"type": "array", "items": node_ref, "minItems": 1}
            required.append("children")
        elif spec.kind == "decorator":
            props["child"] = node_ref
            required.append("child")
        if spec.plugin_kind:
            props["plugin"] = {"type": "string", "description": f"a {spec.plugin_kind} plugin from plugins:"}
        body = {"type": ["object", "null"], "properties": props, "additionalProperties": False}
        if required:
            body["required"] = required
        variants.append({"type": "object", "properties": {name: body}, "required": [name],
                         "additionalProperties": False, "description": spec.doc})
    variants.append({"type": "object", "required": ["subtree"], "additionalProperties": False,
                     "properties": {"subtree": {"type": "object", "required": ["ref"],
                                                "properties": {"ref": {"type": "string"}}}}})
    plugin_variants = []
    for name, spec in sorted(registry.plugins.items()):  # type: ignore[assignment]  # a PluginSpec here (the loop above had NodeSpecs)
        props = {"use": {"const": name}}
        for p in spec.params:
            props[p.name] = dict(_TYPES[p.type], description=(p.doc + (f" [{p.unit}]" if p.unit else "")).strip())
        plugin_variants.append({"type": "object", "properties": props, "required": ["use"],
                                "additionalProperties": False, "description": spec.doc})
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": "botlab mission",
        "type": "object",
        "required": ["mission", "tree"],
        "additionalProperties": False,
        "properties": {
            "mission": {"type": "string"},
            "description": {"type": "string"},
            "robot": {"type": "object"},
            "parameters": {"type": "object"},
            "plugins": {"type": "object", "additionalProperties": {"oneOf": plugin_variants}},
            "include": {"type": ["string", "array"]},
            "subtrees": {"type": "object", "additionalProperties": node_ref},
            "tree": node_ref,
            "record": {"type": "object"},
            "expect": {"type": "object", "properties": {k: {} for k in EXPECT_KEYS}, "additionalProperties": False},
        },
        "$defs": {"node": {"oneOf": variants}},
    }
