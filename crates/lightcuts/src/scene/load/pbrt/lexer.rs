//! The pbrt-v4 tokenizer: quoted strings (with `\` escapes), `[` and `]`,
//! `#` comments to the end of the line, and bare words (directive names,
//! numbers, `true`/`false`), each with its 1-based line. It streams: a token
//! is read only when the parser asks for it, so a huge inline mesh is never
//! held as a token list.

use std::borrow::Cow;

/// What a token is.
#[derive(Clone, Debug, PartialEq)]
pub(super) enum Tok<'a> {
    /// A quoted string, without its quotes and with escapes resolved.
    Str(Cow<'a, str>),
    /// `[`
    Open,
    /// `]`
    Close,
    /// Anything else: a directive name, a number, `true` or `false`.
    Word(&'a str),
}

/// A token and the line it starts on.
#[derive(Clone, Debug, PartialEq)]
pub(super) struct Token<'a> {
    /// The token.
    pub tok: Tok<'a>,
    /// 1-based line.
    pub line: usize,
}

/// How a token reads in a message ("the string \"x\"", "`[`", "`Shape`").
pub(super) fn describe(tok: Option<&Tok<'_>>) -> String {
    match tok {
        None => "the end of the file".into(),
        Some(Tok::Str(s)) => format!("the string \"{s}\""),
        Some(Tok::Open) => "`[`".into(),
        Some(Tok::Close) => "`]`".into(),
        Some(Tok::Word(w)) => format!("`{w}`"),
    }
}

/// A streaming tokenizer over one file's text.
pub(super) struct Lexer<'a> {
    src: &'a str,
    pos: usize,
    line: usize,
    peeked: Option<Token<'a>>,
}

/// A tokenizer error: the line and what is wrong.
pub(super) type LexError = (usize, String);

impl<'a> Lexer<'a> {
    /// A tokenizer at the start of `src`.
    pub fn new(src: &'a str) -> Self {
        Lexer {
            src,
            pos: 0,
            line: 1,
            peeked: None,
        }
    }

    /// The line the tokenizer has reached (for messages at the end of the file).
    pub fn line(&self) -> usize {
        self.line
    }

    /// The next token without consuming it.
    pub fn peek(&mut self) -> Result<Option<&Token<'a>>, LexError> {
        if self.peeked.is_none() {
            self.peeked = self.scan()?;
        }
        Ok(self.peeked.as_ref())
    }

    /// The next token, or `None` at the end of the text.
    pub fn next_token(&mut self) -> Result<Option<Token<'a>>, LexError> {
        match self.peeked.take() {
            Some(t) => Ok(Some(t)),
            None => self.scan(),
        }
    }

    fn scan(&mut self) -> Result<Option<Token<'a>>, LexError> {
        let bytes = self.src.as_bytes();
        // Skip white space and comments.
        loop {
            match bytes.get(self.pos) {
                None => return Ok(None),
                Some(b'\n') => {
                    self.line += 1;
                    self.pos += 1;
                }
                Some(b' ' | b'\t' | b'\r' | b'\x0c' | b'\x0b') => self.pos += 1,
                Some(b'#') => {
                    while let Some(&c) = bytes.get(self.pos) {
                        if c == b'\n' {
                            break;
                        }
                        self.pos += 1;
                    }
                }
                Some(_) => break,
            }
        }
        let line = self.line;
        let start = self.pos;
        let tok = match bytes[start] {
            b'[' => {
                self.pos += 1;
                Tok::Open
            }
            b']' => {
                self.pos += 1;
                Tok::Close
            }
            b'"' => Tok::Str(self.string(line)?),
            _ => {
                while let Some(&c) = bytes.get(self.pos) {
                    if matches!(c, b' ' | b'\t' | b'\r' | b'\n' | b'"' | b'[' | b']' | b'\x0c' | b'\x0b') {
                        break;
                    }
                    self.pos += 1;
                }
                Tok::Word(&self.src[start..self.pos])
            }
        };
        Ok(Some(Token { tok, line }))
    }

    /// A quoted string starting at `self.pos` (the opening quote).
    fn string(&mut self, line: usize) -> Result<Cow<'a, str>, LexError> {
        let bytes = self.src.as_bytes();
        let start = self.pos + 1;
        let mut i = start;
        let mut owned: Option<String> = None;
        let mut run = start; // start of the not yet copied stretch (when `owned`)
        loop {
            match bytes.get(i) {
                None => return Err((line, "unterminated quoted string (no closing `\"`)".into())),
                Some(b'\n') => {
                    return Err((
                        line,
                        "a quoted string runs past the end of its line (missing closing `\"`)".into(),
                    ))
                }
                Some(b'"') => {
                    self.pos = i + 1;
                    return Ok(match owned {
                        None => Cow::Borrowed(&self.src[start..i]),
                        Some(mut s) => {
                            s.push_str(&self.src[run..i]);
                            Cow::Owned(s)
                        }
                    });
                }
                Some(b'\\') => {
                    let s = owned.get_or_insert_with(String::new);
                    s.push_str(&self.src[run..i]);
                    let c = match bytes.get(i + 1) {
                        Some(b'n') => '\n',
                        Some(b't') => '\t',
                        Some(b'r') => '\r',
                        Some(b'b') => '\u{8}',
                        Some(b'f') => '\u{c}',
                        Some(b'\\') => '\\',
                        Some(b'\'') => '\'',
                        Some(b'"') => '"',
                        _ => return Err((line, "unknown escape sequence in a quoted string".into())),
                    };
                    s.push(c);
                    i += 2;
                    run = i;
                }
                Some(_) => i += 1,
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn all(src: &str) -> Vec<(Tok<'_>, usize)> {
        let mut l = Lexer::new(src);
        let mut v = Vec::new();
        while let Some(t) = l.next_token().unwrap() {
            v.push((t.tok, t.line));
        }
        v
    }

    #[test]
    fn tokens_lines_comments_and_escapes() {
        let v = all("Shape \"trianglemesh\" # a comment [ \"x\"\n  \"point3 P\" [0 .25 -1e-3]\n\"a\\\"b\\\\c\"");
        assert_eq!(
            v,
            vec![
                (Tok::Word("Shape"), 1),
                (Tok::Str("trianglemesh".into()), 1),
                (Tok::Str("point3 P".into()), 2),
                (Tok::Open, 2),
                (Tok::Word("0"), 2),
                (Tok::Word(".25"), 2),
                (Tok::Word("-1e-3"), 2),
                (Tok::Close, 2),
                (Tok::Str("a\"b\\c".into()), 3),
            ]
        );
        // Brackets end a bare word.
        assert_eq!(all("[1]").len(), 3);
    }

    #[test]
    fn unterminated_strings_are_errors_with_their_line() {
        let mut l = Lexer::new("\n\nShape \"disk");
        assert_eq!(l.next_token().unwrap().unwrap().tok, Tok::Word("Shape"));
        let (line, msg) = l.next_token().unwrap_err();
        assert_eq!(line, 3);
        assert!(msg.contains("unterminated"), "{msg}");
        let mut l = Lexer::new("\"abc\ndef\"");
        assert_eq!(l.next_token().unwrap_err().0, 1);
    }
}
