#!/usr/bin/env python3
"""Lists the C++ function definitions longer than a limit (default 80 lines) under the given folders.

A function's length is counted from the first line of its declaration to its closing brace. Comments, string and
character literals and preprocessor lines are ignored when braces are matched; nested blocks and lambdas count
towards the function that contains them, and a braced initializer within a declaration (a default argument, a
constructor's member initializer) is part of that declaration. Exit status 1 when any function is over the limit, 0 otherwise.

Usage: check_function_length.py [--max N] ROOT [SUBDIR ...]   (default subdirs: den modules train examples/cli)
"""
import argparse
import os
import re
import sys

SCOPE_KEYWORDS = re.compile(r'\b(namespace|class|struct|union|enum)\b|extern\s*"C"')


def strip_code(text):
    """The text with comments, literals and preprocessor lines blanked (newlines kept, so line numbers hold)."""
    out = []
    i, n = 0, len(text)
    line_start = True
    while i < n:
        c = text[i]
        if line_start and c == '#':
            # A preprocessor line, with its continuations.
            while i < n and text[i] != '\n':
                if text[i] == '\\' and i + 1 < n and text[i + 1] == '\n':
                    out.append('\n')
                    i += 2
                    continue
                i += 1
            continue
        if c == '\n':
            out.append('\n')
            line_start = True
            i += 1
            continue
        if c in ' \t':
            out.append(c)
            i += 1
            continue
        line_start = False
        if text.startswith('//', i):
            while i < n and text[i] != '\n':
                i += 1
            continue
        if text.startswith('/*', i):
            j = text.find('*/', i + 2)
            j = n if j < 0 else j + 2
            out.append(''.join('\n' if ch == '\n' else ' ' for ch in text[i:j]))
            i = j
            continue
        m = re.match(r'(?:u8|u|U|L)?R"([^(\s]*)\(', text[i:i + 40])
        if m:
            end = ')' + m.group(1) + '"'
            j = text.find(end, i + m.end())
            j = n if j < 0 else j + len(end)
            out.append('""' + ''.join('\n' for ch in text[i:j] if ch == '\n'))
            i = j
            continue
        if c == '"' or (c == "'" and not (i > 0 and text[i - 1].isalnum())):
            j = i + 1
            while j < n and text[j] != c and text[j] != '\n':
                j += 2 if text[j] == '\\' else 1
            out.append(c + c)
            i = j + 1
            continue
        out.append(c)
        i += 1
    return ''.join(out)


def is_initializer(h):
    """Whether a '{' after the declaration text h opens a braced initializer inside it rather than a body or a
    scope: inside an open parenthesis (a default argument such as `= {}`), or a member initializer `name{` after
    the parameter list's `) :`."""
    if h.count('(') > h.count(')'):
        return True
    close = h.rfind(')')
    if close < 0:
        return False
    rest = re.sub(r'::', '', h[close + 1:])
    return ':' in rest and re.search(r'[\w>]$', h) is not None


def long_functions(path, limit):
    with open(path, encoding='utf-8', errors='replace') as f:
        code = strip_code(f.read())
    found = []
    stack = []  # entries: (kind, start_line, name)
    header_start = None  # offset where the current header began
    header = []
    line = 1
    header_line = 1
    for ch in code:
        if ch == '\n':
            line += 1
        in_function = any(kind == 'fn' for kind, _, _ in stack)
        if ch == '{':
            if in_function:
                stack.append(('block', line, ''))
                header = []
            elif stack and stack[-1][0] == 'init' or is_initializer(''.join(header).strip()):
                # A braced initializer within a declaration (a default argument, a member initializer): the
                # declaration goes on after it.
                stack.append(('init', line, ''))
                header.append(ch)
            else:
                h = ''.join(header).strip()
                if SCOPE_KEYWORDS.search(h.split('(')[0]) or h.endswith('=') or ')' not in h:
                    stack.append(('scope', line, ''))
                else:
                    name = re.findall(r'([~\w:]+(?:operator\s*\S+)?)\s*\(', h)
                    stack.append(('fn', header_line, name[0] if name else h[:40]))
                header = []
            continue
        if ch == '}':
            if stack:
                kind, start, name = stack.pop()
                if kind == 'init':
                    header.append(ch)
                    continue
                if kind == 'fn':
                    length = line - start + 1
                    if length > limit:
                        found.append((length, start, name))
            header = []
            continue
        if ch == ';' and not in_function:
            header = []
            continue
        if not in_function:
            if not header and not ch.isspace():
                header_line = line
            if header or not ch.isspace():
                header.append(ch)
    return found


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--max', type=int, default=80, help='the most lines a function may have (default 80)')
    parser.add_argument('root')
    parser.add_argument('subdirs', nargs='*', default=['den', 'modules', 'train', 'examples/cli'])
    args = parser.parse_args()
    over = []
    for sub in args.subdirs:
        top = os.path.join(args.root, sub)
        if not os.path.isdir(top):
            print(f'check_function_length: no folder {top}', file=sys.stderr)
            return 2
        for folder, dirs, files in os.walk(top):
            dirs[:] = sorted(d for d in dirs if d not in ('node_modules', 'build'))
            for name in sorted(files):
                if name.endswith(('.cpp', '.h', '.hpp', '.cc')):
                    path = os.path.join(folder, name)
                    for length, start, fn in long_functions(path, args.max):
                        over.append((length, os.path.relpath(path, args.root), start, fn))
    for length, path, start, fn in sorted(over, reverse=True):
        print(f'{path}:{start}: {fn} is {length} lines (at most {args.max})')
    print(f'check_function_length: {len(over)} function(s) over {args.max} lines')
    return 1 if over else 0


if __name__ == '__main__':
    sys.exit(main())
