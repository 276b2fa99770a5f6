//! Typed handles to variables of the joint belief.

/// A handle to variables of a step's joint belief: their positions in the joint, in
/// order. Its dimension is fixed when it is created; only a [`GraphBuilder`](crate::graph::GraphBuilder)
/// makes ports, and a port can only be used with the
/// builder that made it (checked at compile time of the graph).
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct Port {
    pub(crate) graph: u64,
    pub(crate) indices: Vec<usize>,
}

impl Port {
    /// The number of variables.
    pub fn dim(&self) -> usize {
        self.indices.len()
    }

    /// Their positions in the joint belief of the step.
    pub fn indices(&self) -> &[usize] {
        &self.indices
    }
}
