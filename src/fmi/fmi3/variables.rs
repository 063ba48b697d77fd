//! The FMI 3.0 view of a model's declaration: the same [`Variable`]s, with each run of
//! `x[1]`, `x[2]`, …, `x[n]` (also `der(x[1])`, …) that agrees in type, causality,
//! variability, unit and range declared as one array `x` with `<Dimension start="n"/>`, as
//! FMI 3.0 users expect of q, q̇, τ, p and the references. Value references are unique across
//! types: 0 is the independent variable `time`, then 1, 2, … in declaration order. Both the
//! export layer and the XML come from [`fmi3_variables`], so they agree by construction.

use crate::fmi::model::{BaseType, Model, Variable};

/// The value reference of `time` (causality "independent").
pub const TIME_VALUE_REFERENCE: u32 = 0;

/// One FMI 3.0 variable: a scalar (one element) or an array of declared scalars.
#[derive(Debug, Clone, PartialEq)]
pub struct Fmi3Variable {
    pub value_reference: u32,
    /// The FMI 3.0 name: `q` for the array of `q[1]`, `q[2]`; the declared name for a scalar.
    pub name: String,
    /// Indices into `M::VARIABLES`, in element order.
    pub elements: Vec<usize>,
    /// `<Dimension start="n"/>` is written (an array, even of one element).
    pub is_array: bool,
}

impl Fmi3Variable {
    /// The declaration of the first element: what all elements share.
    pub fn declaration<M: Model>(&self) -> &'static Variable<M> {
        &M::VARIABLES[self.elements[0]]
    }

    pub fn len(&self) -> usize {
        self.elements.len()
    }

    pub fn is_empty(&self) -> bool {
        self.elements.is_empty()
    }
}

/// `("x", 2)` for `"x[2]"`, `("der(x)", 1)` for `"der(x[1])"`; `None` for a name without an
/// index.
pub fn split_index(name: &str) -> Option<(String, usize)> {
    let open = name.rfind('[')?;
    let close = open + name[open..].find(']')?;
    let index: usize = name[open + 1..close].parse().ok()?;
    Some((format!("{}{}", &name[..open], &name[close + 1..]), index))
}

/// Whether two declared variables can be elements of one FMI 3.0 array.
fn same_kind<M>(a: &Variable<M>, b: &Variable<M>) -> bool {
    a.base_type() == b.base_type()
        && a.causality == b.causality
        && a.variability == b.variability
        && a.unit == b.unit
        && a.min.to_bits() == b.min.to_bits()
        && a.max.to_bits() == b.max.to_bits()
        && a.start.is_some() == b.start.is_some()
        && a.derivative_of.is_some() == b.derivative_of.is_some()
}

/// The FMI 3.0 variables of `M` after `time`, in value-reference order (1, 2, …).
pub fn fmi3_variables<M: Model>() -> Vec<Fmi3Variable> {
    let declared = M::VARIABLES;
    let mut out: Vec<Fmi3Variable> = Vec::new();
    let mut i = 0;
    while i < declared.len() {
        let mut elements = vec![i];
        let name = match split_index(declared[i].name) {
            Some((base, 1)) => {
                while let Some(&next) = declared.get(i + elements.len()).as_ref() {
                    let continues = split_index(next.name) == Some((base.clone(), elements.len() + 1))
                        && same_kind(&declared[i], next);
                    if !continues {
                        break;
                    }
                    elements.push(i + elements.len());
                }
                base
            }
            _ => declared[i].name.to_string(),
        };
        let is_array = name != declared[i].name;
        i += elements.len();
        out.push(Fmi3Variable { value_reference: out.len() as u32 + 1, name, elements, is_array });
    }
    out
}

/// The instantiation token: the FMI 2.0 GUID, a hash of everything the declaration states
/// (the arrays derive from it), shared by the Co-Simulation, Model Exchange and Scheduled
/// Execution descriptions of one model, which one binary serves.
pub fn instantiation_token<M: Model>() -> String {
    crate::fmi::model::guid::<M>()
}

/// Scheduled Execution's input clock (FMI 3.0 type Clock, a periodic clock of constant
/// interval [`crate::fmi::model::SeDeclaration::interval`]): its name and value reference,
/// the one after the last variable. Every input and output is clocked by it.
pub const SAMPLE_CLOCK_NAME: &str = "sample";

pub fn sample_clock_value_reference<M: Model>() -> u32 {
    fmi3_variables::<M>().len() as u32 + 1
}

/// Model Exchange's event indicators as one local Float64 array of as many elements (FMI 3.0
/// ModelStructure lists event indicators by variable): its name and value reference, the one
/// after the last variable. Reading it gives what fmi3GetEventIndicators gives.
pub const EVENT_INDICATORS_NAME: &str = "z";

pub fn event_indicators_value_reference<M: Model>() -> u32 {
    fmi3_variables::<M>().len() as u32 + 1
}

/// The FMI 3.0 type name of a declared base type.
pub const fn type_name(base: BaseType) -> &'static str {
    match base {
        BaseType::Real => "Float64",
        BaseType::Integer => "Int32",
        BaseType::Boolean => "Boolean",
    }
}

/// For each FMI 3.0 value reference, `Some(index into the list)`; `None` for `time` and gaps.
pub fn by_value_reference(variables: &[Fmi3Variable]) -> Vec<Option<usize>> {
    let last = variables.iter().map(|v| v.value_reference).max().unwrap_or(0) as usize;
    let mut table = vec![None; last + 1];
    for (i, v) in variables.iter().enumerate() {
        table[v.value_reference as usize] = Some(i);
    }
    table
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::models::{FidcController, OftcController, TrajectoryGenerator, TwoLinkArm};

    fn names<M: Model>() -> Vec<String> {
        fmi3_variables::<M>()
            .iter()
            .map(|v| {
                format!("{}{}", v.name, if v.is_array { format!("[{}]", v.len()) } else { String::new() })
            })
            .collect()
    }

    #[test]
    fn index_is_split_from_plain_and_derivative_names() {
        assert_eq!(split_index("q[2]"), Some(("q".into(), 2)));
        assert_eq!(split_index("der(qd[1])"), Some(("der(qd)".into(), 1)));
        assert_eq!(split_index("alpha1"), None);
    }

    #[test]
    fn every_declared_variable_is_one_element_of_one_fmi3_variable() {
        fn check<M: Model>() {
            let vars = fmi3_variables::<M>();
            let mut seen: Vec<usize> = vars.iter().flat_map(|v| v.elements.clone()).collect();
            assert_eq!(seen, (0..M::VARIABLES.len()).collect::<Vec<_>>(), "{}", M::MODEL_IDENTIFIER);
            seen.dedup();
            for (k, v) in vars.iter().enumerate() {
                assert_eq!(v.value_reference, k as u32 + 1);
            }
            let mut unique: Vec<&str> = vars.iter().map(|v| v.name.as_str()).collect();
            unique.sort_unstable();
            unique.dedup();
            assert_eq!(unique.len(), vars.len(), "FMI 3.0 names of {} are unique", M::MODEL_IDENTIFIER);
        }
        check::<TwoLinkArm>();
        check::<OftcController>();
        check::<FidcController>();
        check::<TrajectoryGenerator>();
    }

    #[test]
    fn vectors_become_arrays() {
        let arm = names::<TwoLinkArm>();
        for expected in ["tau[2]", "q[2]", "qd[2]", "p[4]", "der(q)[2]", "der(qd)[2]"] {
            assert!(arm.contains(&expected.to_string()), "{expected} in {arm:?}");
        }
        let fidc = names::<FidcController>();
        for expected in ["q[2]", "q_ref[2]", "tau[2]", "Kp[2]", "alpha1"] {
            assert!(fidc.contains(&expected.to_string()), "{expected} in {fidc:?}");
        }
    }
}
