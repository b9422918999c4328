//! The owned syntax tree of a `.icm` file, with byte spans; no pest types leave `syntax`.

use crate::diag::Span;

/// A name as written, with its place.
#[derive(Clone, Debug, PartialEq)]
pub struct Ident {
    /// The text.
    pub name: String,
    /// Where it was written.
    pub span: Span,
}

/// Binary operators of the expression language.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BinOp {
    /// `+`
    Add,
    /// `-`
    Sub,
    /// `*`
    Mul,
    /// `/`
    Div,
    /// `^`
    Pow,
}

/// An expression as written.
#[derive(Clone, Debug, PartialEq)]
pub struct Expr {
    /// What kind of expression.
    pub kind: ExprKind,
    /// Where it was written.
    pub span: Span,
}

/// The expression forms.
#[derive(Clone, Debug, PartialEq)]
pub enum ExprKind {
    /// A plain number.
    Number(f64),
    /// A number with a unit, e.g. `5 deg` (the unit text is kept, conversion happens in `check`).
    Quantity(f64, String),
    /// A name: parameter, constant, coordinate, input, `I`, ...
    Var(Ident),
    /// A generalised velocity `q'`.
    Velocity(Ident),
    /// `f(a, name = b)`.
    Call(Ident, Vec<Arg>),
    /// Unary minus.
    Neg(Box<Expr>),
    /// A binary operation.
    Binary(BinOp, Box<Expr>, Box<Expr>),
    /// `(a, b, c)`: a column vector.
    Tuple(Vec<Expr>),
    /// `[a, b; c, d]`: a matrix, by rows.
    Matrix(Vec<Vec<Expr>>),
}

/// A call argument, positional or named.
#[derive(Clone, Debug, PartialEq)]
pub struct Arg {
    /// The name for `name = value`.
    pub name: Option<Ident>,
    /// The value.
    pub value: Expr,
}

/// `name = value`.
#[derive(Clone, Debug, PartialEq)]
pub struct Assign {
    /// The left-hand side.
    pub name: Ident,
    /// The right-hand side.
    pub value: Expr,
}

/// A statement with the span of the whole statement.
#[derive(Clone, Debug, PartialEq)]
pub struct Stmt<K> {
    /// The statement.
    pub kind: K,
    /// The whole statement.
    pub span: Span,
}

/// A parsed file.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct File {
    /// Top-level items in source order.
    pub items: Vec<Item>,
}

/// Top-level items.
#[derive(Clone, Debug, PartialEq)]
pub enum Item {
    /// `import "path"`.
    Import(String, Span),
    /// `plant NAME { ... }`.
    Plant(Block<PlantStmt>),
    /// `controller NAME for PLANT { ... }`.
    Controller(Block<ControllerStmt>),
    /// `scenario NAME for C1, C2 { ... }`.
    Scenario(Block<ScenarioStmt>),
    /// Something that is not an item; the first word, for the diagnostic.
    Unknown(Ident),
}

/// A named block with its `for` targets and statements.
#[derive(Clone, Debug, PartialEq)]
pub struct Block<K> {
    /// The block's name.
    pub name: Ident,
    /// What the block is `for` (empty for plants).
    pub targets: Vec<Ident>,
    /// The statements.
    pub stmts: Vec<Stmt<K>>,
    /// The whole block.
    pub span: Span,
}

/// A coordinate or state name with its optional declared unit (`x : m`).
#[derive(Clone, Debug, PartialEq)]
pub struct Decl {
    /// The name.
    pub name: Ident,
    /// The unit as written, with where it was written.
    pub unit: Option<(String, Span)>,
}

/// Statements of a `plant` block.
#[derive(Clone, Debug, PartialEq)]
#[allow(missing_docs)]
pub enum PlantStmt {
    Param {
        name: Ident,
        value: Expr,
        estimate: Option<Span>,
        bounds: Option<(Expr, Expr)>,
    },
    Const {
        name: Ident,
        value: Expr,
    },
    Coord(Vec<Decl>),
    State(Vec<Decl>),
    Input(Vec<Ident>),
    Output(Vec<Ident>),
    Kinetic(Expr),
    Potential(Expr),
    Force {
        coord: Ident,
        value: Expr,
    },
    Equilibrium(Vec<Assign>),
    Actuator {
        name: Ident,
        input: Ident,
        value: Expr,
        limit: Option<(Expr, Expr)>,
    },
    Matrix {
        name: Ident,
        value: Expr,
    },
    Series {
        from: Ident,
        to: Ident,
    },
    Params {
        name: Ident,
        values: Vec<Assign>,
    },
    Gravity(Expr),
    Joint {
        name: Ident,
        /// `revolute` or `prismatic`.
        kind: Ident,
        axis: Ident,
        limit: Option<(Expr, Expr)>,
    },
    Link {
        name: Ident,
        /// `parent NAME`: the link this one hangs from (the previous link unless given).
        parent: Option<Ident>,
        props: Vec<Assign>,
    },
    Actuated(Vec<Ident>),
    Unknown(Ident),
}

/// Statements of a `controller` block.
#[derive(Clone, Debug, PartialEq)]
#[allow(missing_docs)]
pub enum ControllerStmt {
    Sample(Expr),
    Params {
        name: Ident,
        overrides: Vec<Assign>,
    },
    Lqr(Vec<Assign>),
    Continuous,
    Hold(Expr),
    Trigger {
        kind: Ident,
        on: Option<Vec<Ident>>,
        clauses: Vec<(Ident, Expr)>,
    },
    Delay(Expr),
    /// `integral on (OUTPUTS) [weight W] [anti_windup conditional|none]`: integral action on
    /// these outputs' errors.
    Integral {
        outputs: Vec<Ident>,
        weight: Option<Expr>,
        anti_windup: Option<Ident>,
    },
    /// `constrain NAME in (LO, HI) [soft WEIGHT]`: a limit on an input, state or output that
    /// the controller designs for.
    Constrain {
        name: Ident,
        lo: Expr,
        hi: Expr,
        soft: Option<Expr>,
    },
    /// `horizon T [grid T]`: how far ahead the limits hold, and how finely they are checked.
    Horizon {
        horizon: Expr,
        grid: Option<Expr>,
    },
    Redesign(Ident),
    DesignModel(Ident),
    SafeOutput(Expr),
    /// `scalar f32|f64`.
    Scalar(Ident),
    Estimator {
        kind: Expr,
        items: Vec<Stmt<EstimatorItem>>,
    },
    Unknown(Ident),
}

/// Statements inside an `estimator` block.
#[derive(Clone, Debug, PartialEq)]
#[allow(missing_docs)]
pub enum EstimatorItem {
    Estimate {
        names: Vec<Ident>,
        reading: Option<Ident>,
    },
    /// `estimate disturbance on INPUTS` (`bias` false) or `estimate bias on OUTPUTS`.
    Offset {
        bias: bool,
        targets: Vec<Ident>,
    },
    Assign(Assign),
    Unknown(Ident),
}

/// Statements of a `scenario` block.
#[derive(Clone, Debug, PartialEq)]
#[allow(missing_docs)]
pub enum ScenarioStmt {
    Duration(Expr),
    Params {
        name: Ident,
        overrides: Vec<Assign>,
    },
    Reference {
        output: Ident,
        value: Expr,
    },
    At {
        time: Expr,
        target: Ident,
        op: String,
        value: Expr,
    },
    Noise(Vec<(Ident, Expr)>),
    Disturbance {
        input: Ident,
        value: Expr,
    },
    Pulse {
        input: Ident,
        value: Expr,
        from: Expr,
        duration: Expr,
    },
    Pull {
        link: Ident,
        point: Expr,
        force: Expr,
        from: Expr,
        duration: Expr,
    },
    Adapt(Expr),
    Initial(Vec<Assign>),
    Window {
        name: Ident,
        from: Expr,
        to: Expr,
    },
    Friction {
        joint: Ident,
        value: Expr,
    },
    Backlash {
        joint: Ident,
        value: Expr,
    },
    /// `stop when |STATE| > VALUE` (or `STATE < VALUE`, …).
    Stop {
        state: Ident,
        abs: bool,
        above: bool,
        value: Expr,
        span: Span,
    },
    Unknown(Ident),
}
