//! A small, strict JSON reader (RFC 8259) for sopi's model and fit files.
//!
//! Strict: one value with optional whitespace around it, no comments, no trailing
//! commas, no NaN/Infinity literals (Python writes them for non-finite floats; sopi's
//! files hold none), no duplicate keys, valid UTF-8, and at most `MAX_DEPTH` nested
//! arrays and objects. Numbers follow the JSON grammar and are converted by
//! `str::parse::<f64>`, which rounds correctly, so the shortest round-trip reprs Python
//! writes read back bit for bit; a number beyond the range of f64 is an error, not an
//! infinity. Every malformed input is an `Err` naming the line and column, never a panic.

use std::fmt;

/// Arrays and objects nested deeper than this are refused (sopi's files nest about five
/// levels); it also bounds the recursion of the parser.
pub const MAX_DEPTH: usize = 64;

/// A parsed JSON value. Objects keep their members in file order.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    Null,
    Bool(bool),
    Number(f64),
    /// A number written without a fraction or an exponent (`3`, `-0`): what Python's
    /// json reads as an int, so that the fields Python wants as integers (a version, a
    /// count) can be told from `3.0`.
    Integer(f64),
    String(String),
    Array(Vec<Value>),
    Object(Vec<(String, Value)>),
}

impl Value {
    /// The member `key` of an object (`None` for a missing key or a non-object).
    pub fn get(&self, key: &str) -> Option<&Value> {
        match self {
            Value::Object(members) => members.iter().find(|(k, _)| k == key).map(|(_, v)| v),
            _ => None,
        }
    }

    /// What kind of value this is, for error messages.
    pub fn kind(&self) -> &'static str {
        match self {
            Value::Null => "null",
            Value::Bool(_) => "a boolean",
            Value::Number(_) => "a number",
            Value::Integer(_) => "an integer",
            Value::String(_) => "a string",
            Value::Array(_) => "an array",
            Value::Object(_) => "an object",
        }
    }
}

/// Why a text is not valid JSON, and where (1-based line and column, in characters).
#[derive(Debug, Clone, PartialEq)]
pub struct ParseError {
    pub line: usize,
    pub column: usize,
    pub message: String,
}

impl fmt::Display for ParseError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "invalid JSON at line {}, column {}: {}",
            self.line, self.column, self.message
        )
    }
}

impl std::error::Error for ParseError {}

/// Parse one JSON value from `bytes` (UTF-8).
pub fn parse(bytes: &[u8]) -> Result<Value, ParseError> {
    if let Err(e) = std::str::from_utf8(bytes) {
        let mut p = Parser::new(bytes);
        p.pos = e.valid_up_to();
        return Err(p.error("the text is not valid UTF-8"));
    }
    let mut p = Parser::new(bytes);
    p.skip_whitespace();
    let value = p.value(0)?;
    p.skip_whitespace();
    if p.pos < bytes.len() {
        return Err(p.error("unexpected text after the JSON value"));
    }
    Ok(value)
}

struct Parser<'a> {
    bytes: &'a [u8],
    pos: usize,
}

impl<'a> Parser<'a> {
    fn new(bytes: &'a [u8]) -> Self {
        Self { bytes, pos: 0 }
    }

    /// An error at the current position.
    fn error(&self, message: impl Into<String>) -> ParseError {
        let end = self.pos.min(self.bytes.len());
        let before = &self.bytes[..end];
        let line = before.iter().filter(|&&b| b == b'\n').count() + 1;
        let line_start = before
            .iter()
            .rposition(|&b| b == b'\n')
            .map_or(0, |i| i + 1);
        // columns count characters: skip UTF-8 continuation bytes
        let column = before[line_start..]
            .iter()
            .filter(|&&b| b & 0xC0 != 0x80)
            .count()
            + 1;
        ParseError {
            line,
            column,
            message: message.into(),
        }
    }

    fn peek(&self) -> Option<u8> {
        self.bytes.get(self.pos).copied()
    }

    fn skip_whitespace(&mut self) {
        while let Some(b' ' | b'\t' | b'\n' | b'\r') = self.peek() {
            self.pos += 1;
        }
    }

    fn expect_literal(&mut self, word: &str) -> Result<(), ParseError> {
        if self.bytes[self.pos..].starts_with(word.as_bytes()) {
            self.pos += word.len();
            Ok(())
        } else {
            Err(self.error(format!("expected {word}")))
        }
    }

    fn value(&mut self, depth: usize) -> Result<Value, ParseError> {
        match self.peek() {
            None => Err(self.error("unexpected end of input, expected a value")),
            Some(b'{') => self.object(depth + 1),
            Some(b'[') => self.array(depth + 1),
            Some(b'"') => Ok(Value::String(self.string()?)),
            Some(b't') => self.expect_literal("true").map(|_| Value::Bool(true)),
            Some(b'f') => self.expect_literal("false").map(|_| Value::Bool(false)),
            Some(b'n') => self.expect_literal("null").map(|_| Value::Null),
            Some(b'-' | b'0'..=b'9') => self.number().map(|(x, integer)| match integer {
                true => Value::Integer(x),
                false => Value::Number(x),
            }),
            Some(b'N' | b'I') => {
                Err(self
                    .error("NaN and Infinity are not JSON (a model's parameters must be finite)"))
            }
            Some(_) => Err(self.error("expected a value")),
        }
    }

    fn enter(&self, depth: usize) -> Result<(), ParseError> {
        if depth > MAX_DEPTH {
            Err(self.error(format!(
                "arrays and objects nested deeper than {MAX_DEPTH} levels"
            )))
        } else {
            Ok(())
        }
    }

    fn array(&mut self, depth: usize) -> Result<Value, ParseError> {
        self.enter(depth)?;
        self.pos += 1; // '['
        let mut items = Vec::new();
        self.skip_whitespace();
        if self.peek() == Some(b']') {
            self.pos += 1;
            return Ok(Value::Array(items));
        }
        loop {
            self.skip_whitespace();
            items.push(self.value(depth)?);
            self.skip_whitespace();
            match self.peek() {
                Some(b',') => self.pos += 1,
                Some(b']') => {
                    self.pos += 1;
                    return Ok(Value::Array(items));
                }
                None => return Err(self.error("unexpected end of input in an array")),
                Some(_) => return Err(self.error("expected ',' or ']' in an array")),
            }
        }
    }

    fn object(&mut self, depth: usize) -> Result<Value, ParseError> {
        self.enter(depth)?;
        self.pos += 1; // '{'
        let mut members: Vec<(String, Value)> = Vec::new();
        self.skip_whitespace();
        if self.peek() == Some(b'}') {
            self.pos += 1;
            return Ok(Value::Object(members));
        }
        loop {
            self.skip_whitespace();
            if self.peek() != Some(b'"') {
                return Err(self.error(if self.peek().is_none() {
                    "unexpected end of input in an object"
                } else {
                    "expected a string key in an object"
                }));
            }
            let key_at = self.pos;
            let key = self.string()?;
            if members.iter().any(|(k, _)| *k == key) {
                self.pos = key_at;
                return Err(self.error(format!("duplicate key {key:?}")));
            }
            self.skip_whitespace();
            if self.peek() != Some(b':') {
                return Err(self.error("expected ':' after a key"));
            }
            self.pos += 1;
            self.skip_whitespace();
            let value = self.value(depth)?;
            members.push((key, value));
            self.skip_whitespace();
            match self.peek() {
                Some(b',') => self.pos += 1,
                Some(b'}') => {
                    self.pos += 1;
                    return Ok(Value::Object(members));
                }
                None => return Err(self.error("unexpected end of input in an object")),
                Some(_) => return Err(self.error("expected ',' or '}' in an object")),
            }
        }
    }

    fn digits(&mut self) -> usize {
        let start = self.pos;
        while let Some(b'0'..=b'9') = self.peek() {
            self.pos += 1;
        }
        self.pos - start
    }

    /// The number and whether it was written as an integer (no fraction, no exponent).
    fn number(&mut self) -> Result<(f64, bool), ParseError> {
        let start = self.pos;
        let mut integer = true;
        if self.peek() == Some(b'-') {
            self.pos += 1;
        }
        match self.peek() {
            Some(b'0') => {
                self.pos += 1;
                if let Some(b'0'..=b'9') = self.peek() {
                    return Err(self.error("a number must not have leading zeros"));
                }
            }
            Some(b'1'..=b'9') => {
                self.digits();
            }
            Some(b'I') => {
                return Err(
                    self.error("-Infinity is not JSON (a model's parameters must be finite)")
                )
            }
            _ => return Err(self.error("expected a digit")),
        }
        if self.peek() == Some(b'.') {
            self.pos += 1;
            integer = false;
            if self.digits() == 0 {
                return Err(self.error("expected a digit after the decimal point"));
            }
        }
        if let Some(b'e' | b'E') = self.peek() {
            self.pos += 1;
            integer = false;
            if let Some(b'+' | b'-') = self.peek() {
                self.pos += 1;
            }
            if self.digits() == 0 {
                return Err(self.error("expected a digit in the exponent"));
            }
        }
        // the grammar above admits only ASCII, which Rust's float syntax accepts as is
        let text = std::str::from_utf8(&self.bytes[start..self.pos])
            .map_err(|_| self.error("invalid number"))?;
        let x: f64 = text.parse().map_err(|_| self.error("invalid number"))?;
        if !x.is_finite() {
            self.pos = start;
            return Err(self.error(format!("the number {text} is beyond the range of a double")));
        }
        Ok((x, integer))
    }

    fn hex4(&mut self) -> Result<u32, ParseError> {
        let mut v = 0u32;
        for _ in 0..4 {
            let d = match self.peek() {
                Some(c @ b'0'..=b'9') => c - b'0',
                Some(c @ b'a'..=b'f') => c - b'a' + 10,
                Some(c @ b'A'..=b'F') => c - b'A' + 10,
                _ => return Err(self.error("expected four hex digits after \\u")),
            };
            v = v * 16 + u32::from(d);
            self.pos += 1;
        }
        Ok(v)
    }

    fn string(&mut self) -> Result<String, ParseError> {
        self.pos += 1; // '"'
        let mut out = String::new();
        loop {
            let run = self.pos;
            while let Some(c) = self.peek() {
                if c == b'"' || c == b'\\' || c < 0x20 {
                    break;
                }
                self.pos += 1;
            }
            // the input was checked to be UTF-8 and the run ends at an ASCII byte
            out.push_str(
                std::str::from_utf8(&self.bytes[run..self.pos])
                    .map_err(|_| self.error("the text is not valid UTF-8"))?,
            );
            match self.peek() {
                None => return Err(self.error("unexpected end of input in a string")),
                Some(b'"') => {
                    self.pos += 1;
                    return Ok(out);
                }
                Some(b'\\') => {
                    self.pos += 1;
                    let c = match self.peek() {
                        Some(b'"') => '"',
                        Some(b'\\') => '\\',
                        Some(b'/') => '/',
                        Some(b'b') => '\u{8}',
                        Some(b'f') => '\u{c}',
                        Some(b'n') => '\n',
                        Some(b'r') => '\r',
                        Some(b't') => '\t',
                        Some(b'u') => {
                            self.pos += 1;
                            let c = self.unicode_escape()?;
                            out.push(c);
                            continue;
                        }
                        _ => return Err(self.error("invalid escape in a string")),
                    };
                    self.pos += 1;
                    out.push(c);
                }
                Some(_) => {
                    return Err(self.error("a control character must be escaped in a string"))
                }
            }
        }
    }

    /// The character of a \uXXXX escape (after the 'u'), with a surrogate pair.
    fn unicode_escape(&mut self) -> Result<char, ParseError> {
        let hi = self.hex4()?;
        let code = match hi {
            0xD800..=0xDBFF => {
                if !self.bytes[self.pos..].starts_with(b"\\u") {
                    return Err(self.error("a high surrogate must be followed by a low one"));
                }
                self.pos += 2;
                let lo = self.hex4()?;
                if !(0xDC00..=0xDFFF).contains(&lo) {
                    return Err(self.error("a high surrogate must be followed by a low one"));
                }
                0x10000 + ((hi - 0xD800) << 10) + (lo - 0xDC00)
            }
            0xDC00..=0xDFFF => return Err(self.error("a lone low surrogate")),
            c => c,
        };
        char::from_u32(code).ok_or_else(|| self.error("invalid \\u escape"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ok(text: &str) -> Value {
        parse(text.as_bytes()).unwrap_or_else(|e| panic!("{text:?}: {e}"))
    }

    fn err(text: &[u8]) -> ParseError {
        match parse(text) {
            Ok(v) => panic!("{:?} parsed as {v:?}", String::from_utf8_lossy(text)),
            Err(e) => e,
        }
    }

    #[test]
    fn reads_every_kind_of_value() {
        let v = ok(r#" {"a": [1, -2.5, 3e2, true, false, null], "b": {"c": "x\ny"}, "d": []} "#);
        assert_eq!(
            v.get("a"),
            Some(&Value::Array(vec![
                Value::Integer(1.0),
                Value::Number(-2.5),
                Value::Number(300.0),
                Value::Bool(true),
                Value::Bool(false),
                Value::Null,
            ]))
        );
        assert_eq!(
            v.get("b").and_then(|b| b.get("c")),
            Some(&Value::String("x\ny".into()))
        );
        assert_eq!(v.get("d"), Some(&Value::Array(vec![])));
        assert_eq!(ok("{}"), Value::Object(vec![]));
        assert_eq!(ok("0"), Value::Integer(0.0));
        assert_eq!(ok("-0").kind(), "an integer");
        assert_eq!(ok("1.0"), Value::Number(1.0));
    }

    #[test]
    fn numbers_read_back_bit_for_bit() {
        // shortest round-trip reprs (what Python's repr writes), including subnormals and
        // the extremes, must give exactly the double they came from
        let mut samples = vec![
            0.1,
            1.0 / 3.0,
            2.0f64.sqrt(),
            f64::MAX,
            f64::MIN_POSITIVE,
            5e-324,
            -1.2345678901234567e-300,
            123456789012345680.0,
            3.548,
            0.034,
        ];
        let mut x: u64 = 0x9E37_79B9_7F4A_7C15;
        for _ in 0..2000 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let f = f64::from_bits(x);
            if f.is_finite() {
                samples.push(f);
            }
        }
        for f in samples {
            for text in [format!("{f:?}"), format!("{f:e}")] {
                // Rust's {:?} may print "1e300"-style or "0.1"; both are JSON numbers
                // once a missing leading digit is impossible (Rust always writes one)
                let got = match ok(&text) {
                    Value::Number(g) | Value::Integer(g) => g,
                    other => panic!("{other:?}"),
                };
                assert_eq!(got.to_bits(), f.to_bits(), "{text}");
            }
        }
        // exponent forms and signed zero
        assert_eq!(ok("1E+2"), Value::Number(100.0));
        assert_eq!(ok("1e-05"), Value::Number(1e-5));
        match ok("-0.0") {
            Value::Number(z) => assert!(z == 0.0 && z.is_sign_negative()),
            _ => unreachable!(),
        }
    }

    #[test]
    fn refuses_what_json_does_not_allow() {
        for bad in [
            "",
            " ",
            "NaN",
            "Infinity",
            "-Infinity",
            "[NaN]",
            "nan",
            "01",
            "-",
            "1.",
            ".5",
            "1e",
            "1e+",
            "+1",
            "0x10",
            "[1,]",
            "[,1]",
            "{\"a\":1,}",
            "{\"a\" 1}",
            "{a:1}",
            "{'a':1}",
            "[1 2]",
            "tru",
            "nul",
            "\"abc",
            "\"a\\x\"",
            "\"\\u12\"",
            "\"\\ud800\"",
            "\"\\udc00\"",
            "\"\\ud800\\u0041\"",
            "[1] 2",
            "// c\n1",
            "{\"a\":1,\"a\":2}",
            "\"tab\there\"",
            "[",
            "{",
            "{\"a\":",
            "[1,",
        ] {
            err(bad.as_bytes());
        }
        err(b"\"\xff\"");
        err(b"[1, \xc3]");
    }

    #[test]
    fn huge_numbers_are_errors_not_infinities() {
        for bad in ["1e309", "-1e400", "[1, 2e99999]", &"9".repeat(400)] {
            let e = err(bad.as_bytes());
            assert!(e.message.contains("range"), "{bad}: {e}");
        }
        // underflow to a subnormal or zero is a valid (correctly rounded) number
        assert_eq!(ok("1e-400"), Value::Number(0.0));
        assert_eq!(ok("2.5e-324"), Value::Number(5e-324));
    }

    #[test]
    fn nesting_is_limited_without_overflowing_the_stack() {
        let nested = |n: usize| format!("{}{}", "[".repeat(n), "]".repeat(n));
        ok(&nested(MAX_DEPTH));
        let e = err(nested(MAX_DEPTH + 1).as_bytes());
        assert!(e.message.contains("nested"), "{e}");
        // far deeper than any stack could recurse: refused at the limit
        err(nested(1_000_000).as_bytes());
        let objects = format!(
            "{}1{}",
            "{\"a\":".repeat(MAX_DEPTH + 1),
            "}".repeat(MAX_DEPTH + 1)
        );
        err(objects.as_bytes());
    }

    #[test]
    fn every_truncation_of_a_valid_file_is_an_error() {
        let text = r#"{"schema": "sopi-model", "version": 1, "type": "PlayModel",
 "thresholds": [0.0, 1.5e-3], "weights": [-2, 0.25], "q": 0.65, "s": "\u00e9\ud83d\ude00"}"#;
        ok(text);
        for end in 0..text.len() {
            if text.is_char_boundary(end) {
                let e = err(&text.as_bytes()[..end]);
                assert!(e.line >= 1 && e.column >= 1);
            }
        }
    }

    #[test]
    fn every_single_byte_change_is_handled() {
        // fuzz-ish: replace each byte by each of a set of troublesome bytes; parsing
        // must return (Ok or Err), never panic
        let text = br#"{"a": [1.5, -2e3, "x\"y\u0041"], "b": {"c": null, "d": true}}"#;
        for i in 0..text.len() {
            for b in [
                b'{', b'}', b'[', b']', b'"', b'\\', b',', b':', b'-', b'e', b'.', b'0', 0x00,
                0x1f, 0x80, 0xff, b'N', b'u',
            ] {
                let mut t = text.to_vec();
                t[i] = b;
                let _ = parse(&t);
            }
        }
    }

    #[test]
    fn strings_decode_escapes_and_errors_name_the_position() {
        assert_eq!(
            ok(r#""\"\\\/\b\f\n\r\t\u00e9\ud83d\ude00""#),
            Value::String("\"\\/\u{8}\u{c}\n\r\té😀".into())
        );
        let e = err(b"{\n  \"a\": [1,\n   2,,]\n}");
        assert_eq!((e.line, e.column), (3, 6), "{e}");
        assert!(e.to_string().contains("line 3"));
    }
}
