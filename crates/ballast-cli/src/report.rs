//! The pages of a run drawn from its saved files, at the end of a run and by `ballast render`:
//! `timeseries.png` ([`crate::timeseries_plot`]) and `report.html` (issue 14, point 14).
//!
//! `report.html` is one self-contained page: it refers only to the pictures beside it in the
//! output folder by relative paths and fetches nothing (no styles, fonts or scripts from
//! elsewhere). It shows, from the top: the warnings a user should see (the deepest penetration
//! against the depth of sensitivity `d`, retried steps, lost stones, a fill cut short, a run
//! stopped by a fault, the scene's own warnings), the scene's description and resolved
//! settings (`settings.json`), the summary (`summary.json`), the time-series plot, the first
//! and last frames, the animation, the local porosity map and the force chains. A small inline
//! script counts the pictures that loaded into `data-images-loaded` of the page's body, for the
//! browser check (`cargo xtask report-check`).

use crate::atomic::write_atomic;
use crate::run::{RunError, output_error};
use crate::settings::RunSettings;
use serde_json::Value;
use std::fmt::Write as _;
use std::path::Path;

/// File name of the page in an output directory.
pub const REPORT_FILE: &str = "report.html";

/// Deepest penetration, as a share of the smallest depth of sensitivity, above which the page
/// warns: contacts deeper than `d` are lost (docs/near-level.md).
pub const PENETRATION_WARNING_SHARE: f64 = 0.5;

/// Keys of `summary.json` the page leaves out: they depend on the machine and the clock.
pub const MACHINE_KEYS: [&str; 7] = [
    "wall_time_s",
    "fill_wall_time_s",
    "main_wall_time_s",
    "output_wall_time_s",
    "fill_profile",
    "main_profile",
    "threads",
];

/// Writes `timeseries.png` and `report.html` into `dir` from the files there.
pub fn write_pages(dir: &Path) -> Result<(), RunError> {
    crate::timeseries_plot::write_timeseries_plot(dir)?;
    let page = report_html(dir)?;
    let path = dir.join(REPORT_FILE);
    write_atomic(&path, page.as_bytes()).map_err(|e| output_error(&path, e))
}

/// Text with `&`, `<`, `>` and `"` escaped for HTML.
pub fn escape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            c => out.push(c),
        }
    }
    out
}

fn read_summary(dir: &Path) -> Result<Option<Value>, RunError> {
    crate::settings::read_json(&dir.join("summary.json"))
}

/// The warnings of the page, one sentence each, from the summary and the settings.
pub fn run_warnings(summary: Option<&Value>, settings: Option<&RunSettings>) -> Vec<String> {
    let mut warnings = Vec::new();
    let number = |key: &str| summary.and_then(|s| s.get(key)).and_then(Value::as_f64);
    if let Some(status) = summary.and_then(|s| s.get("status")).and_then(Value::as_str)
        && status != "completed"
    {
        warnings.push(format!("The run did not complete: {status}."));
    }
    let depth = settings.and_then(|s| {
        s.materials
            .iter()
            .map(|m| m.sensitivity_depth)
            .fold(None, |d: Option<f64>, x| Some(d.map_or(x, |d| d.min(x))))
    });
    if let (Some(p), Some(d)) = (number("max_penetration"), depth)
        && p > PENETRATION_WARNING_SHARE * d
    {
        warnings.push(format!(
            "The deepest penetration, {:.3} mm, is {:.0} % of the depth of sensitivity d = {:.3} mm: \
             contacts deeper than d are lost; use a smaller dt or a stiffer material.",
            p * 1e3,
            100.0 * p / d,
            d * 1e3
        ));
    }
    if let Some(r) = number("retries").filter(|r| *r > 0.0) {
        warnings.push(format!(
            "{r} steps were retried with a smaller step after a fault."
        ));
    }
    if let Some(n) = number("lost_bodies").filter(|n| *n > 0.0) {
        warnings.push(format!("{n} stones left the box."));
    }
    if summary
        .and_then(|s| s.get("fill_settled"))
        .and_then(Value::as_bool)
        == Some(false)
    {
        warnings.push(
            "The fill was cut short (settle_max_time or --max-fill-time) before the bed settled.".to_owned(),
        );
    }
    for w in settings.map_or(&[][..], |s| &s.warnings[..]) {
        warnings.push(format!("Scene: {w}"));
    }
    warnings
}

/// `x` rounded to six significant digits.
fn significant(x: f64) -> f64 {
    if x == 0.0 || !x.is_finite() {
        return x;
    }
    let digits = 5 - x.abs().log10().floor() as i32;
    let scale = 10f64.powi(digits);
    (x * scale).round() / scale
}

fn table_row(html: &mut String, key: &str, value: &str) {
    let _ = writeln!(
        html,
        "<tr><th>{}</th><td>{}</td></tr>",
        escape(key),
        escape(value)
    );
}

fn value_text(value: &Value) -> String {
    match value {
        Value::String(s) => s.clone(),
        // Six significant digits are plenty on a page; summary.json keeps every digit.
        Value::Number(n) if n.is_f64() => n
            .as_f64()
            .map_or_else(|| n.to_string(), |x| format!("{}", significant(x))),
        Value::Null => "-".to_owned(),
        other => other.to_string(),
    }
}

fn figure(html: &mut String, dir: &Path, file: &str, caption: &str) {
    if dir.join(file).exists() {
        let _ = writeln!(
            html,
            "<figure><img src=\"{0}\" alt=\"{1}\"><figcaption>{1} (<a href=\"{0}\">{0}</a>)</figcaption></figure>",
            escape(file),
            escape(caption)
        );
    }
}

/// The frames of `dir`, sorted.
fn frame_files(dir: &Path) -> Vec<String> {
    let mut frames: Vec<String> = std::fs::read_dir(dir.join("frames"))
        .map(|entries| {
            entries
                .filter_map(|e| e.ok())
                .filter_map(|e| e.file_name().into_string().ok())
                .filter(|name| name.ends_with(".png"))
                .collect()
        })
        .unwrap_or_default();
    frames.sort();
    frames
}

const STYLE: &str = "body{font-family:sans-serif;max-width:1000px;margin:1em auto;padding:0 1em;color:#222}\
h1{font-size:1.5em}h2{font-size:1.2em;border-bottom:1px solid #ccc;margin-top:1.6em}\
table{border-collapse:collapse}th,td{text-align:left;padding:2px 10px;border-bottom:1px solid #eee;vertical-align:top}\
th{font-weight:normal;color:#555}img{max-width:100%;border:1px solid #ddd}figure{margin:1em 0}\
.warnings{background:#fff4e0;border:1px solid #f0b050;padding:.5em 1em}.ok{color:#2a7a2a}\
.pair{display:flex;gap:1em}.pair figure{flex:1}";

/// The page of the run in `dir`.
pub fn report_html(dir: &Path) -> Result<String, RunError> {
    let summary = read_summary(dir)?;
    let settings = RunSettings::read(dir)?;
    let scene_name = summary
        .as_ref()
        .and_then(|s| s.get("scene"))
        .and_then(Value::as_str)
        .unwrap_or("a ballast run")
        .to_owned();
    let mut html = String::new();
    let _ = writeln!(
        html,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\
         <title>ballast: {0}</title><style>{STYLE}</style></head><body>\n<h1>ballast: {0}</h1>",
        escape(&scene_name)
    );
    if let Some(d) = settings.as_ref().and_then(|s| s.description.as_deref()) {
        let _ = writeln!(html, "<p>{}</p>", escape(d));
    }

    html.push_str("<h2>Warnings</h2>\n");
    let warnings = run_warnings(summary.as_ref(), settings.as_ref());
    if warnings.is_empty() {
        html.push_str(
            "<p class=\"ok\">None: the run completed, no stone was lost, no step was retried.</p>\n",
        );
    } else {
        html.push_str("<ul class=\"warnings\">\n");
        for w in &warnings {
            let _ = writeln!(html, "<li>{}</li>", escape(w));
        }
        html.push_str("</ul>\n");
    }

    if let Some(s) = &settings {
        html.push_str("<h2>Settings</h2>\n<table>\n");
        table_row(&mut html, "duration", &format!("{} s", s.duration));
        table_row(
            &mut html,
            "integrator",
            &format!(
                "{}{}, dt = {:.4e} s{}",
                s.integrator,
                if s.integrator == "park" {
                    format!(" ({} Jacobian)", s.jacobian)
                } else {
                    String::new()
                },
                s.dt,
                if s.dt_auto { " (auto)" } else { "" }
            ),
        );
        if let Some([w, h, t]) = s.container {
            table_row(&mut html, "box", &format!("{w} x {h} m, walls {t} m"));
        }
        for v in &s.vibrations {
            table_row(
                &mut html,
                &format!("vibration of {}", v.of),
                &format!(
                    "{} {:.2} mm at {} Hz (peak {:.0} m/s^2), from {} s to {} s, ramps {} s",
                    v.mode,
                    v.amplitude * 1e3,
                    v.frequency,
                    v.peak_acceleration,
                    v.start,
                    v.stop,
                    v.ramp
                ),
            );
        }
        if let Some(f) = &s.fill {
            table_row(&mut html, "fill", f);
        }
        table_row(
            &mut html,
            "bodies",
            &format!("{} explicit, {} sleepers", s.explicit_bodies, s.sleepers),
        );
        for m in &s.materials {
            table_row(
                &mut html,
                &format!("material {}", m.name),
                &format!(
                    "density {} kg/m^3, k_n = {:.3e} N/m, friction {}, d = {:.3} mm",
                    m.density,
                    m.normal_stiffness,
                    m.friction,
                    m.sensitivity_depth * 1e3
                ),
            );
        }
        table_row(
            &mut html,
            "samples",
            &format!("every {} s, stones coloured by {}", s.every, s.color),
        );
        html.push_str("</table>\n");
    }

    if let Some(Value::Object(map)) = &summary {
        html.push_str("<h2>Summary</h2>\n<table>\n");
        // The wall-clock time and the thread count stay in summary.json: the page depends on
        // the simulation only, so that it compares byte for byte (`cargo xtask golden`).
        for (key, value) in map.iter().filter(|(k, _)| !MACHINE_KEYS.contains(&k.as_str())) {
            table_row(&mut html, key, &value_text(value));
        }
        html.push_str("</table>\n");
    }

    html.push_str("<h2>History</h2>\n");
    figure(
        &mut html,
        dir,
        crate::timeseries_plot::TIMESERIES_PLOT,
        "time series: porosity, kinetic energy, bed height, coordination, sliding share",
    );
    let frames = frame_files(dir);
    if let (Some(first), Some(last)) = (frames.first(), frames.last()) {
        html.push_str("<h2>Frames</h2>\n<div class=\"pair\">\n");
        figure(&mut html, dir, &format!("frames/{first}"), "first frame");
        if last != first {
            figure(&mut html, dir, &format!("frames/{last}"), "last frame");
        }
        html.push_str("</div>\n");
    }
    if dir.join("animation.gif").exists() {
        html.push_str("<h2>Animation</h2>\n");
        figure(&mut html, dir, "animation.gif", "animation");
    }
    if dir.join("porosity_local.png").exists() || dir.join("force_chains.png").exists() {
        html.push_str("<h2>Final state</h2>\n");
        figure(&mut html, dir, "porosity_local.png", "local porosity");
        figure(&mut html, dir, "force_chains.png", "force chains");
    }
    html.push_str(
        "<script>window.addEventListener('load',function(){var i=document.images,n=0;\
         for(var k=0;k<i.length;k++){if(i[k].complete&&i[k].naturalWidth>0)n++;}\
         document.body.setAttribute('data-images-loaded',n);\
         document.body.setAttribute('data-images-total',i.length);});</script>\n</body></html>\n",
    );
    Ok(html)
}
