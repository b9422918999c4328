//! JSON views of the model for `--json` (the contract in docs/cli.md).

use serde_json::{json, Value};

use crate::ir::{Controller, Hold, Law, Model, ParamReading, Plant, TriggerKind};

fn plant_json(p: &Plant) -> Value {
    json!({
        "name": p.name,
        "kind": p.kind_name(),
        "states": p.states,
        "inputs": p.inputs,
        "outputs": p.outputs,
        "params": p.params.iter().map(|q| json!({
            "name": q.name, "value": q.value, "estimate": q.estimable, "bounds": q.bounds.map(|(l, h)| [l, h]),
        })).collect::<Vec<_>>(),
        "param_sets": p.param_sets.keys().collect::<Vec<_>>(),
        "actuator": p.actuator.as_ref().map(|a| json!({"name": a.name, "input": p.inputs[a.input], "limit": a.limit.map(|(l, h)| [l, h])})),
    })
}

fn controller_json(model: &Model, c: &Controller) -> Value {
    let plant = model.plant_of(c);
    let (law, hold, trigger) = match &c.law {
        Law::Continuous => ("continuous", Value::Null, Value::Null),
        Law::Intermittent { hold, trigger } => {
            let hold = match hold {
                Hold::SystemMatched => json!({"kind": "system_matched"}),
                Hold::Tapping {
                    p,
                    n,
                    horizon,
                    cost,
                } => json!({
                    "kind": "tapping", "p": p, "N": n, "horizon": horizon,
                    "cost": match cost { crate::ir::HoldCost::Terminal => "terminal", crate::ir::HoldCost::Full => "full" },
                }),
            };
            let kind = match trigger.kind {
                TriggerKind::PredictionError => "prediction_error",
                TriggerKind::ClosedLoopError => "closed_loop_error",
                TriggerKind::Clock => "clock",
            };
            let on: Vec<&str> = (0..plant.states.len())
                .filter(|&i| {
                    trigger
                        .weights
                        .get(i)
                        .and_then(|r| r.get(i))
                        .is_some_and(|w| *w != 0.0)
                })
                .map(|i| plant.states[i].as_str())
                .collect();
            let trigger = json!({
                "kind": kind, "on": on, "threshold": trigger.threshold,
                "min_interval": trigger.min_interval, "sampling_delay": trigger.sampling_delay,
                "clock_driven": trigger.threshold == 0.0,
            });
            ("intermittent", hold, trigger)
        }
    };
    let estimator = c.estimator.as_ref().map(|e| {
        json!({
            "kind": e.kind.name(),
            "estimates": e.estimated.iter().map(|&i| plant.params[i].name.as_str()).collect::<Vec<_>>(),
            "reading": match e.reading { ParamReading::Value => "value", ParamReading::Factor => "factor" },
        })
    });
    json!({
        "name": c.name,
        "plant": plant.name,
        "design_model": model.plants[c.design_plant].name,
        "law": law,
        "sample": c.sample,
        "delay": c.delay,
        "hold": hold,
        "trigger": trigger,
        "estimator": estimator,
        "redesign": c.redesign.name(),
        "param_set": c.param_set,
    })
}

/// `icc check --json`: plants, controllers (with plant, hold, trigger, estimator, redesign) and
/// scenarios (with their controllers).
pub fn check_json(model: &Model) -> Value {
    json!({
        "plants": model.plants.iter().map(plant_json).collect::<Vec<_>>(),
        "controllers": model.controllers.iter().map(|c| controller_json(model, c)).collect::<Vec<_>>(),
        "scenarios": model.scenarios.iter().map(|s| {
            let names: Vec<&str> = s.controllers.iter().map(|&i| model.controllers[i].name.as_str()).collect();
            json!({
                "name": s.name,
                "controller": names.first(),
                "controllers": names,
                "duration": s.duration,
            })
        }).collect::<Vec<_>>(),
    })
}

/// Diagnostics as JSON: `[{"level", "message", "file", "line", "column", "notes"}]`.
pub fn diagnostics_json(map: &crate::SourceMap, diags: &[crate::Diagnostic]) -> Value {
    Value::Array(
        diags
            .iter()
            .map(|d| {
                let (line, column) = map.line_col(d.span());
                let file = map
                    .files
                    .get(d.span().file as usize)
                    .map(|f| f.path.display().to_string());
                json!({
                    "level": if d.is_warning() { "warning" } else { "error" },
                    "message": d.message,
                    "file": file,
                    "line": line,
                    "column": column,
                    "notes": d.notes,
                })
            })
            .collect(),
    )
}
