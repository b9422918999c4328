//! Snapshots of the derived equations of the three reference models, in readable form, so that
//! a change in what icc derives is reviewed like code.

use icc::mechanics::derive;
use icc::sym::Var;

fn model(name: &str) -> icc::Designed {
    icc::load(std::path::Path::new(&format!("../models/{name}.icm")))
        .1
        .expect("valid model")
}

fn equations(plant: &icc::ir::Plant) -> String {
    let d = derive(plant);
    let coords: Vec<String> = plant.states[..plant.states.len() / 2].to_vec();
    let name = |v: Var| match v {
        Var::Param(i) => plant.params[i as usize].name.clone(),
        Var::Coord(i) => coords[i as usize].clone(),
        Var::Vel(i) => format!("{}'", coords[i as usize]),
        Var::Input(i) => plant.inputs[i as usize].clone(),
        other => format!("{other:?}"),
    };
    let mech = d.mechanical.as_ref().expect("a mechanical plant");
    let mut s = String::new();
    for (i, row) in mech.mass.iter().enumerate() {
        for (j, &e) in row.iter().enumerate() {
            s.push_str(&format!(
                "M[{},{}] = {}\n",
                i + 1,
                j + 1,
                d.graph.display(e, &name)
            ));
        }
    }
    for (label, v) in [
        ("Cq'", &mech.coriolis),
        ("G", &mech.gravity),
        ("T", &mech.forces),
    ] {
        for (i, &e) in v.iter().enumerate() {
            s.push_str(&format!(
                "{label}[{}] = {}\n",
                i + 1,
                d.graph.display(e, &name)
            ));
        }
    }
    s.push_str(&format!(
        "expression size (nodes of f and h): {}\n",
        d.size()
    ));
    s
}

#[test]
fn rotpen_equations_of_motion() {
    let m = model("rotpen");
    insta::assert_snapshot!("rotpen_equations", equations(m.plant("rotpen").unwrap()));
}

#[test]
fn tulip_chain_equations_of_motion() {
    let m = model("tulip");
    let d = derive(m.plant("tulip").unwrap());
    let mech = d.mechanical.as_ref().unwrap();
    // The chain's M and G are long; snapshot their size and the gravity terms only.
    let name = |v: Var| format!("{v:?}");
    let g: Vec<String> = mech
        .gravity
        .iter()
        .map(|&e| d.graph.display(e, &name))
        .collect();
    insta::assert_snapshot!(
        "tulip_gravity",
        format!("{}\nexpression size: {}", g.join("\n"), d.size())
    );
}

#[test]
fn linearisations() {
    for (file, plant) in [
        ("rotpen", "rotpen"),
        ("standing", "standing"),
        ("tulip", "tulip_linear"),
        ("tulip", "tulip"),
    ] {
        let m = model(file);
        let index = m.plant_id(plant).unwrap();
        let r = icc::report::linear_report(&m, index, None).expect("linearised");
        insta::assert_snapshot!(format!("linearize_{plant}"), r.text());
    }
}
