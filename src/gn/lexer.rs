//! Tcl-shaped lexing: a script is commands, a command is words.
//!
//! One command per line, `;` also ends a command, a trailing `\` continues the line, words
//! split on blanks, `{...}` groups words (nesting, no substitution), `"..."` is a string,
//! and `#` starts a comment where a command could start. Substitution (`$NAME`) is not
//! done here: it depends on `set` commands run in order, so the parser does it.
//!
//! The lexer hands out one command at a time ([`Lexer::next_command`]), so what it holds
//! is one command's words, not the whole script's.

use super::diag::{Diagnostic, Span, MAX_ERRORS};

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WordKind {
    /// A plain word: backslash escapes and `$` substitution apply.
    Bare,
    /// `"..."`: like a bare word, but blanks and `;` do not end it.
    Quoted,
    /// `{...}`: taken literally.
    Braced,
}

/// A word as written: its kind, its whole extent and the extent of its body (the text
/// inside the delimiters).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RawWord {
    pub kind: WordKind,
    pub span: Span,
    pub body: Span,
}

/// Words a command keeps at most: no command takes more than about 40, and the words
/// past this are not kept, so one long command cannot fill memory with word records.
pub const MAX_WORDS: usize = 256;

/// A command as written: one or more words.
#[derive(Clone, Debug, PartialEq)]
pub struct RawCommand {
    /// The first [`MAX_WORDS`] words.
    pub words: Vec<RawWord>,
    /// From the first word's start to the last word's end.
    pub span: Span,
    /// The first word past [`MAX_WORDS`], if the command has more.
    pub extra_word: Option<Span>,
}

/// Splits `src` into commands. Lexing goes on after a recoverable error; an unclosed
/// brace or quote ends it, since everything after it belongs to the open word.
pub fn lex(src: &str) -> (Vec<RawCommand>, Vec<Diagnostic>) {
    let mut lexer = Lexer::new(src);
    let commands = std::iter::from_fn(|| lexer.next_command()).collect();
    (commands, lexer.errors)
}

/// Commands one at a time, and the lexical errors found so far.
pub struct Lexer<'a> {
    src: &'a [u8],
    pos: usize,
    /// Errors found so far, in script order.
    pub errors: Vec<Diagnostic>,
}

impl<'a> Lexer<'a> {
    pub fn new(src: &'a str) -> Lexer<'a> {
        Lexer { src: src.as_bytes(), pos: 0, errors: Vec::new() }
    }

    /// Records an error: the first [`MAX_ERRORS`] are kept (the parser stops there).
    fn error(&mut self, d: Diagnostic) {
        if self.errors.len() < MAX_ERRORS {
            self.errors.push(d);
        }
    }

    /// The next command, or `None` at the end of the script or after an unclosed word.
    pub fn next_command(&mut self) -> Option<RawCommand> {
        loop {
            // Between commands: blanks, empty lines and `;` separators.
            loop {
                self.skip_blanks();
                match self.peek() {
                    Some(b'\n' | b';') => self.pos += 1,
                    _ => break,
                }
            }
            match self.peek() {
                None => return None,
                Some(b'#') => self.skip_comment(),
                Some(_) => return self.command(),
            }
        }
    }
    fn peek(&self) -> Option<u8> {
        self.src.get(self.pos).copied()
    }

    fn at_backslash_newline(&self) -> bool {
        self.src.get(self.pos) == Some(&b'\\') && matches!(self.src.get(self.pos + 1), Some(b'\n'))
            || self.src.get(self.pos) == Some(&b'\\')
                && self.src.get(self.pos + 1) == Some(&b'\r')
                && self.src.get(self.pos + 2) == Some(&b'\n')
    }

    /// Skips blanks and line continuations inside a command.
    fn skip_blanks(&mut self) {
        loop {
            match self.peek() {
                Some(b' ' | b'\t' | b'\r' | 0x0b | 0x0c) => self.pos += 1,
                Some(b'\\') if self.at_backslash_newline() => {
                    self.pos += if self.src[self.pos + 1] == b'\r' { 3 } else { 2 };
                }
                _ => return,
            }
        }
    }

    /// A comment runs to the end of the line; a trailing `\` continues it, as in Tcl.
    fn skip_comment(&mut self) {
        while let Some(c) = self.peek() {
            if c == b'\n' {
                return;
            }
            if c == b'\\' && self.pos + 1 < self.src.len() {
                self.pos += 2;
            } else {
                self.pos += 1;
            }
        }
    }

    /// One command. `None` when an unclosed word ended the script.
    fn command(&mut self) -> Option<RawCommand> {
        let mut words: Vec<RawWord> = Vec::new();
        let mut extra_word = None;
        let mut last = None;
        loop {
            self.skip_blanks();
            match self.peek() {
                None | Some(b'\n' | b';') => break,
                Some(_) => {
                    let word = self.word()?;
                    last = Some(word.span);
                    if words.len() < MAX_WORDS {
                        words.push(word);
                    } else if extra_word.is_none() {
                        extra_word = Some(word.span);
                    }
                }
            }
        }
        let span = match (words.first(), last) {
            (Some(first), Some(last)) => first.span.to(last),
            _ => Span::new(self.pos, self.pos),
        };
        Some(RawCommand { words, span, extra_word })
    }

    fn word(&mut self) -> Option<RawWord> {
        let start = self.pos;
        match self.peek() {
            Some(b'{') => {
                let body_start = self.pos + 1;
                let body_end = self.matching_brace()?;
                self.pos = body_end + 1;
                self.expect_word_end("close-brace");
                Some(RawWord {
                    kind: WordKind::Braced,
                    span: Span::new(start, body_end + 1),
                    body: Span::new(body_start, body_end),
                })
            }
            Some(b'"') => {
                self.pos += 1;
                loop {
                    match self.peek() {
                        None => {
                            self.error(
                                Diagnostic::new(
                                    Span::new(start, start + 1),
                                    "unclosed `\"`: the string runs to the end of the script",
                                )
                                .with_help("add the closing `\"`"),
                            );
                            return None;
                        }
                        Some(b'"') => break,
                        Some(b'\\') => self.pos += 2.min(self.src.len() - self.pos),
                        Some(_) => self.pos += 1,
                    }
                }
                let body_end = self.pos;
                self.pos += 1;
                self.expect_word_end("close-quote");
                Some(RawWord {
                    kind: WordKind::Quoted,
                    span: Span::new(start, body_end + 1),
                    body: Span::new(start + 1, body_end),
                })
            }
            _ => {
                while let Some(c) = self.peek() {
                    match c {
                        b' ' | b'\t' | b'\r' | b'\n' | b';' | 0x0b | 0x0c => break,
                        b'\\' if self.at_backslash_newline() => break,
                        b'\\' => self.pos += 2.min(self.src.len() - self.pos),
                        _ => self.pos += 1,
                    }
                }
                Some(RawWord {
                    kind: WordKind::Bare,
                    span: Span::new(start, self.pos),
                    body: Span::new(start, self.pos),
                })
            }
        }
    }

    /// The offset of the `}` closing the `{` at `self.pos`, honouring nesting and
    /// backslash escapes. Records an error and returns `None` if there is none.
    fn matching_brace(&mut self) -> Option<usize> {
        let open = self.pos;
        let mut depth = 0usize;
        let mut i = self.pos;
        while i < self.src.len() {
            match self.src[i] {
                b'\\' => i += 1,
                b'{' => depth += 1,
                b'}' => {
                    depth -= 1;
                    if depth == 0 {
                        return Some(i);
                    }
                }
                _ => {}
            }
            i += 1;
        }
        self.error(
            Diagnostic::new(Span::new(open, open + 1), "unclosed `{`: the braces are unbalanced")
                .with_help("add the matching `}`"),
        );
        self.pos = self.src.len();
        None
    }

    /// After `}` or `"` a word must end; Tcl calls anything else "extra characters".
    fn expect_word_end(&mut self, what: &str) {
        match self.peek() {
            None | Some(b' ' | b'\t' | b'\r' | b'\n' | b';' | 0x0b | 0x0c) => {}
            Some(b'\\') if self.at_backslash_newline() => {}
            Some(_) => {
                let extra = self.pos;
                while !matches!(self.peek(), None | Some(b' ' | b'\t' | b'\r' | b'\n' | b';')) {
                    self.pos += 1;
                }
                self.error(
                    Diagnostic::new(Span::new(extra, self.pos), format!("extra characters after {what}"))
                        .with_help("separate words with a space"),
                );
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn words(src: &str) -> Vec<Vec<&str>> {
        let (cmds, errors) = lex(src);
        assert!(errors.is_empty(), "{errors:?}");
        cmds.iter().map(|c| c.words.iter().map(|w| &src[w.body.start..w.body.end]).collect()).collect()
    }

    #[test]
    fn commands_end_at_newline_and_semicolon() {
        assert_eq!(words("a b\nc;d e\n\n;;f"), vec![vec!["a", "b"], vec!["c"], vec!["d", "e"], vec!["f"]]);
    }

    #[test]
    fn backslash_newline_continues_a_command() {
        assert_eq!(words("a b \\\n  c\nd"), vec![vec!["a", "b", "c"], vec!["d"]]);
        assert_eq!(words("a \\\r\n c"), vec![vec!["a", "c"]]);
    }

    #[test]
    fn braces_group_and_nest() {
        assert_eq!(words("m {{0 1 2} {3 4 5}} x"), vec![vec!["m", "{0 1 2} {3 4 5}", "x"]]);
        assert_eq!(words("a {x\ny;z}"), vec![vec!["a", "x\ny;z"]]);
    }

    #[test]
    fn quotes_make_one_word() {
        assert_eq!(words("a \"b c; d\" e"), vec![vec!["a", "b c; d", "e"]]);
        assert_eq!(words(r#"a "x\"y""#), vec![vec!["a", r#"x\"y"#]]);
    }

    #[test]
    fn hash_is_a_comment_only_where_a_command_starts() {
        assert_eq!(
            words("# c\na b # not a comment\n  # c2\nc ;# trailing"),
            vec![vec!["a", "b", "#", "not", "a", "comment"], vec!["c"]]
        );
        assert_eq!(words("# continued \\\n still comment\nx"), vec![vec!["x"]]);
    }

    #[test]
    fn unclosed_brace_is_reported_at_the_opening() {
        let (_, errors) = lex("a b\nc {1 2\n");
        assert_eq!(errors.len(), 1);
        assert_eq!(errors[0].span, Span::new(6, 7));
        assert!(errors[0].message.contains("unclosed `{`"));
    }

    #[test]
    fn unclosed_quote_is_reported_at_the_opening() {
        let (_, errors) = lex("a \"b c\n");
        assert_eq!(errors[0].span, Span::new(2, 3));
        assert!(errors[0].message.contains("unclosed `\"`"));
    }

    #[test]
    fn extra_characters_after_close_brace() {
        let (cmds, errors) = lex("a {b}c d\n");
        assert_eq!(errors.len(), 1);
        assert_eq!(errors[0].span, Span::new(5, 6));
        assert_eq!(cmds[0].words.len(), 3);
    }
}
