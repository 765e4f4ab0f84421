//! Every key documented in docs/scene-format.md has a bad-value test, generated from the
//! documentation's tables: for each row, a value that breaks the row's type or range is put
//! into a valid scene that holds every section, and the scene parser must refuse the scene with
//! an error of one line that names the key's path (`key \`fill.shape.vertices\`: ...`; the
//! CLI prints it as it is, cli.rs). A
//! row whose type has no rule here fails the test, so a newly documented key cannot go
//! untested. The rules between keys (one of two keys, ranges of pairs) have cases of their
//! own below.

use std::path::Path;

use ballast_scene::scene::parse_scene;

fn docs() -> String {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/scene-format.md");
    std::fs::read_to_string(path).expect("docs/scene-format.md")
}

/// A valid scene with every section: two materials, a vibrated box, a free body, a fill with
/// grading and shape, and a loaded sleeper.
const BASE: &str = r#"
description = "every section"

[simulation]
duration = 0.1
dt = "auto"
integrator = "park"
jacobian = "block"
gravity = [0.0, -9.81]
seed = 1
threads = 1
newton_tolerance = 1e-3
newton_increment_tolerance = 1e-9
max_newton_iterations = 50

[output]
every = 0.01
frames = false
color = "velocity"
track = [0]
vtk = false
porosity_window = 0.1
gif = false

[[material]]
name = "granite"
density = 2700.0
thickness = 1.0
normal_stiffness = 2.0e7
restitution = 0.3
friction = 0.6
tangential_stiffness = 1.0e7
tangential_damping = 0.0
sensitivity_depth = 0.0015

[[material]]
name = "steel"
density = 7800.0
normal_stiffness = 2.0e7
normal_damping = 10.0
friction = 0.3
sensitivity_depth = 0.0015

[container]
width = 0.6
height = 0.6
material = "granite"
wall_thickness = 0.05

[container.vibration]
mode = "combined"
amplitude = 0.002
frequency = 40.0
phase = 1.0
start = 0.01
ramp = 0.01
stop = 0.09

[[body]]
vertices = [[1.0, 1.0], [1.05, 1.0], [1.05, 1.05], [1.0, 1.05]]
velocity = [0.0, 0.0]
angular_velocity = 0.0
material = "steel"
fixed = false
force = [0.0, 0.0]

[fill]
method = "rain"
count = 20
material = "granite"
settle_kinetic_energy = 1e-3
settle_max_time = 0.2

[fill.grading]
sieves_mm = [19.0, 25.4, 38.1, 50.8]
passing_percent = [0.0, 37.5, 95.0, 100.0]

[fill.shape]
vertices = [5, 9]
elongation = [1.0, 1.6]
irregularity = 0.3
convex = true

[[sleeper]]
width = 0.2
height = 0.1
x = 0.3
material = "steel"
load = 100.0
"#;

/// The key path prefix of a documentation section, from its heading.
fn section_prefix(heading: &str) -> Option<&'static str> {
    let table = [
        ("Top level", ""),
        ("`[simulation]`", "simulation."),
        ("`[output]`", "output."),
        ("`[[material]]`", "material[0]."),
        ("`[container.vibration]`", "container.vibration."),
        ("`[container]`", "container."),
        ("`[[body]]`", "body[0]."),
        ("(`motion`)", "body[0].motion."),
        ("`[fill]`", "fill."),
        ("`grading`", "fill.grading."),
        ("`shape`", "fill.shape."),
        ("`[[sleeper]]`", "sleeper[0]."),
    ];
    table.iter().find(|(m, _)| heading.contains(m)).map(|(_, p)| *p)
}

/// Every documented key: (full path, type column).
fn documented_keys() -> Vec<(String, String)> {
    let mut prefix: Option<&str> = None;
    let mut keys = Vec::new();
    for line in docs().lines() {
        if line.starts_with('#') {
            prefix = section_prefix(line);
            continue;
        }
        let cells: Vec<&str> = line.split('|').map(str::trim).collect();
        if cells.len() < 4 || !cells[1].starts_with('`') {
            continue;
        }
        let (Some(prefix), Some(key)) = (
            prefix,
            cells[1].strip_prefix('`').and_then(|k| k.strip_suffix('`')),
        ) else {
            continue;
        };
        keys.push((format!("{prefix}{key}"), cells[2].to_string()));
    }
    keys
}

/// A value (TOML) that breaks a key of the given documented type, or `None` if no rule knows
/// the type.
fn bad_value(path: &str, kind: &str) -> Option<String> {
    // Keys whose row gives a range or a reference that the type alone does not show.
    let special = match path {
        "container.vibration.stop" => Some("0.005"),   // before start
        "fill.shape.vertices" => Some("[5, 65]"),      // more than 64
        "fill.shape.elongation" => Some("[1.6, 1.2]"), // min > max
        "output.track" => Some("[0, 0]"),              // an id twice
        "fill.height" => Some("-0.1"),
        "fill.count" => Some("0"),
        _ => None,
    };
    if let Some(value) = special {
        return Some(value.to_owned());
    }
    // `integer, lo to hi`: one above the range.
    if let Some((_, high)) = kind
        .strip_prefix("integer, ")
        .and_then(|range| range.split_once(" to "))
    {
        let high: i64 = high.trim().parse().ok()?;
        return Some((high + 1).to_string());
    }
    let rules: [(&str, &str); 22] = [
        ("number > 0 or `\"auto\"`", "0.0"),
        ("number > 0", "-1.0"),
        ("number >= 0", "-1.0"),
        ("number in (0, 1]", "1.5"),
        ("number in [0, 1)", "1.0"),
        ("integer >= 1", "0"),
        ("integer >= 0", "-1"),
        ("`[min, max]` integers", "[9, 5]"),
        ("`[min, max]`", "[2.0, 1.0]"),
        ("array of `[x, y]`", "[[0.0, 0.0], [1.0, 0.0]]"),
        ("array of numbers > 0", "[-19.0, 25.4, 38.1, 50.8]"),
        ("array of numbers", "[\"a\", 37.5, 95.0, 100.0]"),
        ("array of body ids", "[99]"),
        ("material name", "\"no-such-material\""),
        ("vibration table", "3"),
        ("motion table", "3"),
        ("table", "3"),
        ("boolean", "\"yes\""),
        ("string", "3"),
        ("`[", "[1.0]"), // a pair given as one number
        ("`\"", "\"no-such-choice\""),
        ("number", "\"x\""),
    ];
    rules
        .iter()
        .find(|(t, _)| kind.starts_with(t))
        .map(|(_, v)| v.to_string())
}

/// Sets `path` (e.g. `body[0].motion.velocity`) in `doc` to `value`, creating tables.
fn set(doc: &mut toml::Table, path: &str, value: toml::Value) {
    let parts: Vec<&str> = path.split('.').collect();
    let mut table = doc;
    for part in &parts[..parts.len() - 1] {
        let (name, index) = match part.split_once('[') {
            Some((n, i)) => (n, Some(i.trim_end_matches(']').parse::<usize>().unwrap())),
            None => (*part, None),
        };
        let entry = table
            .entry(name.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        table = match (entry, index) {
            (toml::Value::Array(a), Some(i)) => a[i].as_table_mut().unwrap(),
            (toml::Value::Table(t), None) => t,
            (other, _) => panic!("{path}: {other:?} is not a table"),
        };
    }
    table.insert(parts[parts.len() - 1].to_string(), value);
}

fn remove(doc: &mut toml::Table, path: &str) {
    let (parent, last) = path.rsplit_once('.').unwrap_or(("", path));
    let table = if parent.is_empty() {
        doc
    } else {
        let mut t = doc;
        for part in parent.split('.') {
            t = match part.split_once('[') {
                Some((n, i)) => t[n].as_array_mut().unwrap()
                    [i.trim_end_matches(']').parse::<usize>().unwrap()]
                .as_table_mut()
                .unwrap(),
                None => t[part].as_table_mut().unwrap(),
            };
        }
        t
    };
    table.remove(last);
}

fn parse_value(text: &str) -> toml::Value {
    let doc: toml::Table = toml::from_str(&format!("v = {text}")).unwrap();
    doc["v"].clone()
}

/// The parser on `doc` written as a file `name`: its error message, `None` when it accepts it.
fn check(name: &str, doc: &toml::Table) -> Option<String> {
    let file = format!("{}.toml", name.replace(['[', ']', '.'], "_"));
    parse_scene(&toml::to_string(doc).unwrap(), &file)
        .err()
        .map(|e| e.to_string())
}

fn base() -> toml::Table {
    toml::from_str(BASE).unwrap()
}

/// Adjusts the base scene for keys that only exist in a certain setting.
fn prepared_for(path: &str) -> toml::Table {
    let mut doc = base();
    if path.starts_with("body[0].motion.") {
        for key in ["velocity", "angular_velocity", "force", "fixed"] {
            remove(&mut doc, &format!("body[0].{key}"));
        }
        if path != "body[0].motion.velocity" {
            set(&mut doc, "body[0].motion.velocity", parse_value("[0.0, 0.1]"));
        }
        if path == "body[0].motion.vibration" {
            remove(&mut doc, "body[0].motion.velocity");
        }
    }
    if path == "fill.height" {
        remove(&mut doc, "fill.count");
    }
    if path == "material[0].normal_damping" {
        remove(&mut doc, "material[0].restitution");
    }
    doc
}

fn assert_refused_naming(label: &str, doc: &toml::Table, key: &str) -> Result<(), String> {
    match check(label, doc) {
        Some(message) if message.lines().count() == 1 && message.contains(&format!("`{key}")) => Ok(()),
        other => Err(format!(
            "{label}: expected one line naming `{key}`, got: {other:?}"
        )),
    }
}

#[test]
fn the_base_scene_is_valid() {
    assert_eq!(check("base", &base()), None);
}

#[test]
fn every_documented_key_refuses_a_bad_value_naming_its_path() {
    let keys = documented_keys();
    // The documentation's tables hold about seventy keys; a parse that found few is broken.
    assert!(
        keys.len() > 60,
        "only {} keys found in docs/scene-format.md",
        keys.len()
    );
    let mut failures = Vec::new();
    for (path, kind) in &keys {
        let Some(value) = bad_value(path, kind) else {
            failures.push(format!(
                "{path}: no bad-value rule for the documented type `{kind}`"
            ));
            continue;
        };
        let mut doc = prepared_for(path);
        set(&mut doc, path, parse_value(&value));
        if let Err(e) = assert_refused_naming(path, &doc, path) {
            failures.push(format!("{e} (value {value})"));
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {} keys:\n{}",
        failures.len(),
        keys.len(),
        failures.join("\n")
    );
}

/// A rule between keys: (label, keys to set with their values, keys to remove, key the message
/// names).
type BetweenKeys<'a> = (&'a str, Vec<(&'a str, &'a str)>, Vec<&'a str>, &'a str);

/// Rules between keys, each with the key the message must name.
#[test]
fn rules_between_keys_are_refused_naming_a_key() {
    let cases: Vec<BetweenKeys> = vec![
        // (label, keys to set, keys to remove, key the message names)
        (
            "fixed with a velocity",
            vec![("body[0].fixed", "true"), ("body[0].velocity", "[1.0, 0.0]")],
            vec![],
            "body[0]",
        ),
        (
            "fixed with a force",
            vec![("body[0].fixed", "true"), ("body[0].force", "[1.0, 0.0]")],
            vec!["body[0].velocity"],
            "body[0]",
        ),
        (
            "fixed with an angular velocity",
            vec![("body[0].fixed", "true"), ("body[0].angular_velocity", "1.0")],
            vec!["body[0].velocity", "body[0].force"],
            "body[0]",
        ),
        (
            "motion with velocity and vibration",
            vec![
                ("body[0].motion.velocity", "[0.0, 1.0]"),
                (
                    "body[0].motion.vibration",
                    "{ mode = \"vertical\", amplitude = 0.01, frequency = 10.0 }",
                ),
            ],
            vec![
                "body[0].velocity",
                "body[0].force",
                "body[0].fixed",
                "body[0].angular_velocity",
            ],
            "body[0].motion",
        ),
        (
            "restitution and damping",
            vec![("material[0].normal_damping", "1.0")],
            vec![],
            "material[0]",
        ),
        ("count and height", vec![("fill.height", "0.2")], vec![], "fill"),
        (
            "sleeper motion with load",
            vec![("sleeper[0].motion", "{ velocity = [0.0, -0.1] }")],
            vec![],
            "sleeper[0]",
        ),
        (
            "sleeper height zero",
            vec![("sleeper[0].height", "0.0")],
            vec![],
            "sleeper[0].height",
        ),
        (
            "ramps longer than the vibration",
            vec![("container.vibration.ramp", "0.05")],
            vec![],
            "container.vibration",
        ),
        (
            "vertices min above max",
            vec![("fill.shape.vertices", "[9, 5]")],
            vec![],
            "fill.shape.vertices",
        ),
        (
            "more than 64 vertices",
            vec![("fill.shape.vertices", "[5, 65]")],
            vec![],
            "fill.shape.vertices",
        ),
        (
            "elongation min above max",
            vec![("fill.shape.elongation", "[1.6, 1.2]")],
            vec![],
            "fill.shape.elongation",
        ),
        (
            "negative friction",
            vec![("material[0].friction", "-0.1")],
            vec![],
            "material[0].friction",
        ),
        (
            "negative damping",
            vec![("material[1].normal_damping", "-1.0")],
            vec![],
            "material[1].normal_damping",
        ),
        (
            "vibration frequency zero",
            vec![("container.vibration.frequency", "0.0")],
            vec![],
            "container.vibration.frequency",
        ),
        (
            "fill method unknown",
            vec![("fill.method", "\"pour\"")],
            vec![],
            "fill.method",
        ),
        (
            "settle time zero",
            vec![("fill.settle_max_time", "0.0")],
            vec![],
            "fill.settle_max_time",
        ),
        (
            "output every zero",
            vec![("output.every", "0.0")],
            vec![],
            "output.every",
        ),
        (
            "porosity window negative",
            vec![("output.porosity_window", "-0.1")],
            vec![],
            "output.porosity_window",
        ),
        (
            "gravity of three components",
            vec![("simulation.gravity", "[0.0, -9.81, 0.0]")],
            vec![],
            "simulation.gravity",
        ),
        (
            "newton tolerance zero",
            vec![("simulation.newton_tolerance", "0.0")],
            vec![],
            "simulation.newton_tolerance",
        ),
        (
            "newton increment tolerance negative",
            vec![("simulation.newton_increment_tolerance", "-1e-9")],
            vec![],
            "simulation.newton_increment_tolerance",
        ),
        (
            "thickness zero",
            vec![("material[0].thickness", "0.0")],
            vec![],
            "material[0].thickness",
        ),
        (
            "tangential stiffness negative",
            vec![("material[0].tangential_stiffness", "-1.0")],
            vec![],
            "material[0].tangential_stiffness",
        ),
        (
            "tangential damping negative",
            vec![("material[0].tangential_damping", "-1.0")],
            vec![],
            "material[0].tangential_damping",
        ),
        (
            "sensitivity depth zero",
            vec![("material[0].sensitivity_depth", "0.0")],
            vec![],
            "material[0].sensitivity_depth",
        ),
        (
            "container width zero",
            vec![("container.width", "0.0")],
            vec![],
            "container.width",
        ),
        (
            "container height negative",
            vec![("container.height", "-0.6")],
            vec![],
            "container.height",
        ),
        (
            "container material unknown",
            vec![("container.material", "\"wood\"")],
            vec![],
            "container.material",
        ),
        (
            "vibration phase not a number",
            vec![("container.vibration.phase", "\"half\"")],
            vec![],
            "container.vibration.phase",
        ),
        (
            "vibration start negative",
            vec![("container.vibration.start", "-0.01")],
            vec![],
            "container.vibration.start",
        ),
    ];
    let mut failures = Vec::new();
    for (label, sets, removes, key) in &cases {
        let mut doc = base();
        for path in removes {
            remove(&mut doc, path);
        }
        for (path, value) in sets {
            set(&mut doc, path, parse_value(value));
        }
        if let Err(e) = assert_refused_naming(label, &doc, key) {
            failures.push(e);
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {} cases:\n{}",
        failures.len(),
        cases.len(),
        failures.join("\n")
    );
}
