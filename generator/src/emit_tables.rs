//! The emitter's constant tables, written as text directly (issue 11): the same bytes
//! prettyplease writes for a `pub static NAME: TYPE = [..];` of float literals, without
//! building, parsing and pretty-printing a token stream of megabytes of literals.
//!
//! [`crate::emit::emit`] passes each [`Item`] to prettyplease with a placeholder value
//! ([`placeholder`]) and replaces the placeholder's line by [`splice`]. The layout is
//! prettyplease's for an array of non-literal-integer elements (`expr_array`, a consistent
//! box of indent 4): an array is written on one line when it fits the margin (89 columns,
//! counting the text that follows up to the next break: `;` after the item, `,` after an
//! element but the last), otherwise one element per line, each followed by `,`.
//! `tests` compare the bytes with prettyplease's on arrays around every breaking width.

use crate::emit::{Item, Shape, float_text};
use crate::error::GenError;
use crate::grid::Scalar;

/// prettyplease's line width.
const MARGIN: usize = 89;
/// prettyplease's least space on a line, whatever the indentation.
const MIN_SPACE: usize = 60;
/// prettyplease's block indentation.
const INDENT: usize = 4;

/// One array element: a literal's text or a nested array.
#[derive(Clone, Debug, PartialEq)]
pub(crate) enum Node {
    /// A float literal, `-` included.
    Leaf(String),
    /// A nested array.
    List(Vec<Node>),
}

impl Node {
    /// Length in bytes on one line.
    fn flat_len(&self) -> usize {
        match self {
            Node::Leaf(s) => s.len(),
            Node::List(v) => {
                2 + v.iter().map(Node::flat_len).sum::<usize>() + 2 * v.len().saturating_sub(1)
            }
        }
    }

    fn write_flat(&self, out: &mut String) {
        match self {
            Node::Leaf(s) => out.push_str(s),
            Node::List(v) => {
                out.push('[');
                for (i, n) in v.iter().enumerate() {
                    if i > 0 {
                        out.push_str(", ");
                    }
                    n.write_flat(out);
                }
                out.push(']');
            }
        }
    }

    /// Write at column `col` of a line indented by `indent`, followed (before the next
    /// break) by `trailing` bytes.
    fn write(&self, out: &mut String, indent: usize, col: usize, trailing: usize) {
        let space = MARGIN.saturating_sub(indent).max(MIN_SPACE);
        let used = col.saturating_sub(indent) + self.flat_len() + trailing;
        match self {
            Node::List(v) if !v.is_empty() && used > space => {
                out.push('[');
                let inner = indent + INDENT;
                for (i, n) in v.iter().enumerate() {
                    out.push('\n');
                    push_spaces(out, inner);
                    let last = i + 1 == v.len();
                    n.write(out, inner, inner, usize::from(!last));
                    out.push(',');
                }
                out.push('\n');
                push_spaces(out, indent);
                out.push(']');
            }
            _ => self.write_flat(out),
        }
    }
}

fn push_spaces(out: &mut String, n: usize) {
    out.extend(std::iter::repeat_n(' ', n));
}

fn row(values: &[f64], scalar: Scalar, what: &str, r: usize) -> Result<Node, GenError> {
    values
        .iter()
        .enumerate()
        .map(|(c, v)| float_text(*v, scalar, what, r, c).map(Node::Leaf))
        .collect::<Result<Vec<_>, _>>()
        .map(Node::List)
}

/// The value of `item` as a tree of literals; the errors (and their order) of
/// [`crate::emit::float_tokens`] on the same values.
pub(crate) fn item_value(item: &Item, scalar: Scalar) -> Result<Node, GenError> {
    let matrix = |values: &[f64], what: &str| -> Result<Node, GenError> {
        if item.cols == 0 {
            return Ok(Node::List(vec![Node::List(Vec::new()); item.rows]));
        }
        values
            .chunks(item.cols)
            .enumerate()
            .map(|(r, chunk)| row(chunk, scalar, what, r))
            .collect::<Result<Vec<_>, _>>()
            .map(Node::List)
    };
    match &item.shape {
        Shape::Vector(_) => row(&item.values, scalar, &item.name, 0),
        Shape::Matrix(..) => matrix(&item.values, &item.name),
        Shape::Stack(..) => {
            let per = (item.rows * item.cols).max(1);
            item.values
                .chunks(per)
                .enumerate()
                .map(|(k, mat)| {
                    let what = format!("{}[{k}]", item.name);
                    if item.cols == 0 {
                        return Ok(Node::List(Vec::new()));
                    }
                    mat.chunks(item.cols)
                        .enumerate()
                        .map(|(r, chunk)| row(chunk, scalar, &what, r))
                        .collect::<Result<Vec<_>, _>>()
                        .map(Node::List)
                })
                .collect::<Result<Vec<_>, _>>()
                .map(Node::List)
        }
    }
}

/// The identifier standing for table `k` in the token stream given to prettyplease.
pub(crate) fn placeholder(k: usize) -> String {
    format!("EMIT_TABLE_PLACEHOLDER_{k}")
}

/// Replace every line `PREFIX = EMIT_TABLE_PLACEHOLDER_k;` of prettyplease's `text` by
/// `PREFIX = [..];` with `tables[k]` laid out as prettyplease lays it out there.
pub(crate) fn splice(text: &str, tables: &[Node]) -> Result<String, GenError> {
    let extra: usize = tables.iter().map(|t| t.flat_len() * 2).sum();
    let mut out = String::with_capacity(text.len() + extra);
    let mut used = vec![false; tables.len()];
    const MARK: &str = "EMIT_TABLE_PLACEHOLDER_";
    for line in text.split_inclusive('\n') {
        let body = line.strip_suffix('\n').unwrap_or(line);
        let found = body.rfind(MARK).and_then(|at| {
            let rest = body.get(at + MARK.len()..)?.strip_suffix(';')?;
            let k: usize = rest.parse().ok()?;
            Some((at, k))
        });
        match found.and_then(|(at, k)| Some((at, k, tables.get(k)?))) {
            Some((at, k, table)) => {
                let prefix = body.get(..at).unwrap_or_default();
                let indent = prefix.len() - prefix.trim_start().len();
                out.push_str(prefix);
                table.write(&mut out, indent, prefix.len(), 1);
                out.push(';');
                out.push_str(&line[body.len()..]);
                if let Some(u) = used.get_mut(k) {
                    *u = true;
                }
            }
            None => out.push_str(line),
        }
    }
    if let Some(k) = used.iter().position(|u| !u) {
        return Err(GenError::Numerical {
            stage: "emit",
            message: format!("table {k} has no place in the formatted module"),
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proc_macro2::TokenStream;
    use quote::{format_ident, quote};

    /// prettyplease's text of `pub static NAME: T = value;` (the reference).
    fn reference(name: &str, ty: &str, value: &TokenStream) -> String {
        let name = format_ident!("{name}");
        let ty: TokenStream = ty.parse().unwrap_or_default();
        let file = quote! { #[doc = " d"] pub static #name: #ty = #value; };
        match syn::parse2::<syn::File>(file) {
            Ok(f) => prettyplease::unparse(&f),
            Err(e) => format!("{e}"),
        }
    }

    fn tokens(n: &Node) -> TokenStream {
        match n {
            Node::Leaf(s) => s.parse().unwrap_or_default(),
            Node::List(v) => {
                let inner = v.iter().map(tokens);
                quote!([#(#inner),*])
            }
        }
    }

    fn ours(name: &str, ty: &str, value: &Node) -> Result<String, GenError> {
        let skeleton = reference(name, ty, &{
            let p = format_ident!("{}", placeholder(0));
            quote!(#p)
        });
        splice(&skeleton, std::slice::from_ref(value))
    }

    fn leaf(i: usize, width: usize) -> Node {
        // Widths 3 … : "1.0", "-1.0", "1.25", … ; alternating signs.
        let digits = "1".repeat(width.saturating_sub(2).max(1));
        let s = format!("{}.{digits}", i % 10);
        Node::Leaf(if i % 3 == 1 { format!("-{s}") } else { s })
    }

    #[test]
    fn tables_are_byte_identical_to_prettyplease_around_every_width() {
        let mut cases = 0;
        // Vectors: every start column, so every row length meets the margin.
        for name_len in 1..=75 {
            let name = "X".repeat(name_len);
            for n in [0usize, 1, 2, 3, 5, 8] {
                for width in [3usize, 8, 19] {
                    let v = Node::List((0..n).map(|i| leaf(i, width)).collect());
                    let want = reference(&name, "[Real; NU]", &tokens(&v));
                    assert_eq!(
                        ours(&name, "[Real; NU]", &v).ok(),
                        Some(want.clone()),
                        "{want}"
                    );
                    cases += 1;
                }
            }
        }
        // Matrices and stacks: rows of every length around the margin at indents 4 and 8.
        for name_len in [1usize, 30] {
            let name = "X".repeat(name_len);
            for n in 0..14 {
                for width in 3..=12 {
                    for rows in [1usize, 2, 3] {
                        let m = Node::List(
                            (0..rows)
                                .map(|r| Node::List((0..n).map(|i| leaf(i + r, width)).collect()))
                                .collect(),
                        );
                        let ty = "[[Real; NX]; NR]";
                        let want = reference(&name, ty, &tokens(&m));
                        assert_eq!(ours(&name, ty, &m).ok(), Some(want.clone()), "{want}");
                        let s = Node::List(vec![m.clone(), m]);
                        let ty = "[[[Real; NX]; NR]; NK]";
                        let want = reference(&name, ty, &tokens(&s));
                        assert_eq!(ours(&name, ty, &s).ok(), Some(want.clone()), "{want}");
                        cases += 2;
                    }
                }
            }
        }
        assert!(cases > 1000, "{cases}");
    }

    #[test]
    fn a_table_without_its_placeholder_is_an_error() {
        let t = Node::List(vec![Node::Leaf("1.0".into())]);
        assert!(splice("pub static A: [Real; N] = [1.0];\n", &[t]).is_err());
    }
}
