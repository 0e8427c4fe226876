//! The object catalog both sides agree on: object labels and their
//! categories (`../shared/CONTRACT.md` §4). A goal's `assign` maps a category
//! (or a label, or `"*"`) to a container; the planner and the success check
//! resolve an object's target through this table.
//!
//! The simulator's object library (shapes, sizes, colours, meshes) lives on
//! the edge and refers to these labels.

/// `shape`: the paper's geometric items.
pub const SHAPE: &str = "shape";
/// `food`: the paper's kitchen items.
pub const FOOD: &str = "food";

/// Every known label and its category.
pub const LABELS: &[(&str, &str)] = &[
    ("cube", SHAPE),
    ("tennis_ball", SHAPE),
    ("baseball", SHAPE),
    ("banana", FOOD),
    ("mustard_bottle", FOOD),
    ("sugar_box", FOOD),
    ("apple", FOOD),
    ("mug", FOOD),
];

/// The category of a label, if the catalog knows it.
pub fn category_of(label: &str) -> Option<&'static str> {
    LABELS.iter().find(|(l, _)| *l == label).map(|(_, c)| *c)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_contract_labels_are_there() {
        for l in ["cube", "tennis_ball", "baseball"] {
            assert_eq!(category_of(l), Some(SHAPE), "{l}");
        }
        for l in ["banana", "mustard_bottle", "sugar_box", "apple", "mug"] {
            assert_eq!(category_of(l), Some(FOOD), "{l}");
        }
        assert_eq!(category_of("wrench"), None);
    }
}
