//! `graph!`: propel's one-step graph in a few lines.
//!
//! The macro is syntactic: it turns statements into calls of
//! `propel::graph::GraphBuilder` and evaluates to
//! `propel::Result<propel::graph::GraphBuilder>`. Grammar (`;`-terminated statements):
//!
//! ```text
//! state x: DIM;                 // the state port x (dimension: any usize expression)
//! y = node(PORT);               // add the node held by local variable `node`, named "node"
//! y = PORT;                     // a port expression: a[0, 2], [a, b], a + b
//! next PORT;                    // the feedback edge x_{t+1} = PORT
//! cost node(PORT);              // a cost node
//! mark node;                    // mark node's parameters for gradients
//! PORT := name | name[i, j, ..] | [PORT, PORT, ..] | PORT + PORT
//! ```
//!
//! Errors that the macro can know are compile errors pointing at the user's tokens: a
//! port or node used before it is defined, a port name defined twice, a missing
//! `state`, `next` or `cost`.

use proc_macro::TokenStream;
use proc_macro2::{Span, TokenStream as Tokens};
use quote::{quote, quote_spanned};
use std::collections::HashSet;
use syn::parse::{Parse, ParseStream};
use syn::punctuated::Punctuated;
use syn::spanned::Spanned;
use syn::{Expr, Ident, LitInt, Token, bracketed, parenthesized};

mod kw {
    syn::custom_keyword!(state);
    syn::custom_keyword!(next);
    syn::custom_keyword!(cost);
    syn::custom_keyword!(mark);
}

/// A port expression.
enum Port {
    Name(Ident),
    Select(Ident, Vec<LitInt>),
    Concat(Span, Vec<Port>),
    Add(Box<Port>, Box<Port>, Span),
}

impl Parse for Port {
    fn parse(input: ParseStream) -> syn::Result<Self> {
        let first = Self::parse_atom(input)?;
        if input.peek(Token![+]) {
            let plus: Token![+] = input.parse()?;
            let rest: Port = input.parse()?;
            return Ok(Port::Add(Box::new(first), Box::new(rest), plus.span));
        }
        Ok(first)
    }
}

impl Port {
    fn parse_atom(input: ParseStream) -> syn::Result<Self> {
        if input.peek(syn::token::Bracket) {
            let content;
            let b = bracketed!(content in input);
            let items: Punctuated<Port, Token![,]> = Punctuated::parse_terminated(&content)?;
            return Ok(Port::Concat(b.span.join(), items.into_iter().collect()));
        }
        let name: Ident = input.parse()?;
        if input.peek(syn::token::Bracket) {
            let content;
            bracketed!(content in input);
            let idx: Punctuated<LitInt, Token![,]> = Punctuated::parse_terminated(&content)?;
            return Ok(Port::Select(name, idx.into_iter().collect()));
        }
        Ok(Port::Name(name))
    }

    /// Port names this expression reads, for the use-before-definition check.
    fn names<'a>(&'a self, out: &mut Vec<&'a Ident>) {
        match self {
            Port::Name(n) | Port::Select(n, _) => out.push(n),
            Port::Concat(_, items) => items.iter().for_each(|p| p.names(out)),
            Port::Add(a, b, _) => {
                a.names(out);
                b.names(out);
            }
        }
    }

    /// Tokens computing this port (a `propel::graph::Port`) with builder `g`;
    /// `name` names the node an addition creates.
    fn tokens(&self, g: &Ident, name: &str, counter: &mut usize) -> Tokens {
        match self {
            Port::Name(n) => quote!(#n.clone()),
            Port::Select(n, idx) => quote_spanned!(n.span()=> #g.select(&#n, &[#(#idx),*])?),
            Port::Concat(span, items) => {
                let parts: Vec<Tokens> = items.iter().map(|p| p.tokens(g, name, counter)).collect();
                quote_spanned!(*span=> { let __parts = [#(#parts),*]; #g.concat(&__parts.iter().collect::<Vec<_>>()) })
            }
            Port::Add(a, b, span) => {
                let (ta, tb) = (a.tokens(g, name, counter), b.tokens(g, name, counter));
                *counter += 1;
                let label = if *counter == 1 {
                    name.to_string()
                } else {
                    format!("{name}#{counter}")
                };
                quote_spanned!(*span=> { let (__a, __b) = (#ta, #tb); #g.add(#label, &__a, &__b)? })
            }
        }
    }
}

enum Stmt {
    State(Ident, Expr),
    Node(Ident, Ident, Port),
    Alias(Ident, Port),
    Next(Span, Port),
    Cost(Ident, Port),
    Mark(Ident),
}

impl Parse for Stmt {
    fn parse(input: ParseStream) -> syn::Result<Self> {
        let stmt = if input.peek(kw::state) {
            input.parse::<kw::state>()?;
            let name: Ident = input.parse()?;
            input.parse::<Token![:]>()?;
            let dim: Expr = input.parse()?;
            Stmt::State(name, dim)
        } else if input.peek(kw::next) {
            let k: kw::next = input.parse()?;
            Stmt::Next(k.span, input.parse()?)
        } else if input.peek(kw::cost) {
            input.parse::<kw::cost>()?;
            let node: Ident = input.parse()?;
            let content;
            parenthesized!(content in input);
            Stmt::Cost(node, content.parse()?)
        } else if input.peek(kw::mark) {
            input.parse::<kw::mark>()?;
            Stmt::Mark(input.parse()?)
        } else {
            let out: Ident = input.parse()?;
            input.parse::<Token![=]>()?;
            if input.peek(Ident) && input.peek2(syn::token::Paren) {
                let node: Ident = input.parse()?;
                let content;
                parenthesized!(content in input);
                Stmt::Node(out, node, content.parse()?)
            } else {
                Stmt::Alias(out, input.parse()?)
            }
        };
        input.parse::<Token![;]>()?;
        Ok(stmt)
    }
}

struct Graph(Vec<Stmt>);

impl Parse for Graph {
    fn parse(input: ParseStream) -> syn::Result<Self> {
        let mut stmts = Vec::new();
        while !input.is_empty() {
            stmts.push(input.parse()?);
        }
        Ok(Graph(stmts))
    }
}

fn expand(graph: Graph) -> syn::Result<Tokens> {
    let g = Ident::new("__propel_graph", Span::mixed_site());
    let mut defined: HashSet<String> = HashSet::new();
    let mut nodes: HashSet<String> = HashSet::new();
    let mut body = Vec::new();
    let mut state = None;
    let (mut has_next, mut has_cost) = (false, false);
    let check_uses = |port: &Port, defined: &HashSet<String>| -> syn::Result<()> {
        let mut names = Vec::new();
        port.names(&mut names);
        match names
            .into_iter()
            .find(|n| !defined.contains(&n.to_string()))
        {
            Some(n) => Err(syn::Error::new(
                n.span(),
                format!("port `{n}` is used before it is defined"),
            )),
            None => Ok(()),
        }
    };
    let define = |name: &Ident, defined: &mut HashSet<String>| -> syn::Result<()> {
        if !defined.insert(name.to_string()) {
            return Err(syn::Error::new(
                name.span(),
                format!("port `{name}` is defined twice"),
            ));
        }
        Ok(())
    };
    for stmt in &graph.0 {
        match stmt {
            Stmt::State(name, dim) => {
                if state.is_some() {
                    return Err(syn::Error::new(name.span(), "a graph has one state"));
                }
                define(name, &mut defined)?;
                state = Some(
                    quote_spanned!(dim.span()=> let mut #g = ::propel::graph::GraphBuilder::new(#dim);),
                );
                body.push(quote!(let #name = #g.state();));
            }
            _ if state.is_none() => {
                return Err(syn::Error::new(
                    Span::call_site(),
                    "graph! must start with `state NAME: DIM;`",
                ));
            }
            Stmt::Node(out, node, port) => {
                check_uses(port, &defined)?;
                define(out, &mut defined)?;
                nodes.insert(node.to_string());
                let label = node.to_string();
                let p = port.tokens(&g, &label, &mut 0);
                body.push(quote_spanned!(node.span()=> let #out = { let __input = #p; #g.node(#label, #node, &__input)? };));
            }
            Stmt::Alias(out, port) => {
                check_uses(port, &defined)?;
                define(out, &mut defined)?;
                let p = port.tokens(&g, &out.to_string(), &mut 0);
                body.push(quote!(let #out = #p;));
            }
            Stmt::Next(span, port) => {
                check_uses(port, &defined)?;
                has_next = true;
                let p = port.tokens(&g, "next", &mut 0);
                body.push(
                    quote_spanned!(*span=> { let __next = #p; #g.set_next_state(&__next)?; }),
                );
            }
            Stmt::Cost(node, port) => {
                check_uses(port, &defined)?;
                has_cost = true;
                nodes.insert(node.to_string());
                let label = node.to_string();
                let p = port.tokens(&g, &label, &mut 0);
                body.push(quote_spanned!(node.span()=> { let __input = #p; #g.cost(#label, #node, &__input)?; }));
            }
            Stmt::Mark(node) => {
                if !nodes.contains(&node.to_string()) {
                    return Err(syn::Error::new(
                        node.span(),
                        format!("`{node}` is not a node of this graph (yet)"),
                    ));
                }
                let label = node.to_string();
                body.push(quote_spanned!(node.span()=> #g.mark(#label)?;));
            }
        }
    }
    let state = state.ok_or_else(|| {
        syn::Error::new(
            Span::call_site(),
            "graph! must start with `state NAME: DIM;`",
        )
    })?;
    if !has_next {
        return Err(syn::Error::new(
            Span::call_site(),
            "graph! needs a `next PORT;` statement (the feedback edge)",
        ));
    }
    if !has_cost {
        return Err(syn::Error::new(
            Span::call_site(),
            "graph! needs at least one `cost NODE(PORT);` statement",
        ));
    }
    Ok(quote! {
        (|| -> ::propel::Result<::propel::graph::GraphBuilder> {
            #state
            #(#body)*
            ::core::result::Result::Ok(#g)
        })()
    })
}

/// A one-step graph in a few lines; evaluates to
/// `propel::Result<propel::graph::GraphBuilder>`. See the crate documentation for
/// the grammar.
#[proc_macro]
pub fn graph(input: TokenStream) -> TokenStream {
    let parsed = syn::parse_macro_input!(input as Graph);
    match expand(parsed) {
        Ok(t) => t.into(),
        Err(e) => e.to_compile_error().into(),
    }
}
